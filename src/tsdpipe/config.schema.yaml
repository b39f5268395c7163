$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  tsd-repro pipeline configuration. Validated (and defaults filled) before any job runs;
  unknown keys are errors.
type: object
$defs:
  episodes:
    # At most policy.evaluate.EPISODES_PER_EVAL_SEED: the initial states of evaluation seeds s and
    # s + 1 must not overlap (tests/tsdpipe/test_config.py checks the two agree).
    type: integer
    minimum: 1
    maximum: 1000
additionalProperties: false
properties:
  tasks:
    description: Robomimic tasks to run.
    type: array
    minItems: 1
    uniqueItems: true
    items:
      type: string
      enum: [lift, can, square, tool_hang, transport]
    default: [lift, can]
  results_dir:
    description: Folder of every pipeline artifact (relative to the working directory).
    type: string
    default: results
  figures_dir:
    description: Folder of every figure (PNG and PDF).
    type: string
    default: figures
  demos:
    description: Demonstration source (stage 1).
    type: object
    additionalProperties: false
    default: {}
    properties:
      source:
        description: "scripted: robosuite scripted expert (offline). robomimic: download Robomimic PH low-dim files."
        type: string
        enum: [scripted, robomimic]
        default: scripted
      n_demos:
        description: Successful demonstrations per task for the scripted source (the full set B).
        type: integer
        minimum: 2
        default: 100
      seed:
        description: Seed of the scripted expert (initial states, speed profiles, via points).
        type: integer
        minimum: 0
        default: 0
      replay_demos:
        description: Demos per task whose recorded actions are replayed in the replay check (0 = all).
        type: integer
        minimum: 0
        default: 0
      robomimic:
        type: object
        additionalProperties: false
        default: {}
        properties:
          version:
            description: "v1.5 matches robosuite 1.5; v1.4.1 needs converted controller configs and has different object observations."
            type: string
            enum: [v1.5, v1.4.1]
            default: v1.5
          base_url:
            description: "Override of the download host (mirrors, tests): the Hugging Face Hub endpoint for v1.5 (as HF_ENDPOINT), the URL prefix of {task}/ph/<file> for v1.4.1; null = the official one of the version."
            type: [string, "null"]
            default: null
          data_dir:
            description: Where downloaded files and their lock file (sizes, sha256) live.
            type: string
            default: data/robomimic
  tsd:
    description: Trajectory Saliency Detector (stage 2).
    type: object
    additionalProperties: false
    default: {}
    properties:
      orientation:
        description: Use end-effector quaternions in the DTW distance (with params.orientation_weight_m_per_rad > 0).
        type: boolean
        default: false
      params:
        description: TSDConfig fields to override (see src/tsd/config.py for names, units and defaults).
        type: object
        default: {}
  datasets:
    description: Datasets built from demos and TSD masks (stage 3).
    type: object
    additionalProperties: false
    default: {}
    properties:
      names:
        description: >
          Datasets to build per task. A3_expand_salient / A3_expand_full (dataset expansion: A3 plus
          new simulator recordings of the held-out demos' salient intervals / plus as many frames of
          whole held-out demos) need the scripted source (demos.source scripted) and re-run the
          simulator; one job builds both.
        type: array
        uniqueItems: true
        items:
          type: string
          enum: [A1, A2, A3, B1, B2, B3, B2_no_agile, B2_no_precise, A3_expand_salient, A3_expand_full]
        default: [A1, A2, A3, B1, B2, B3, B2_no_agile, B2_no_precise, A3_expand_salient, A3_expand_full]
      a_fraction:
        description: Share of the demos in the base subset A.
        type: number
        exclusiveMinimum: 0
        maximum: 1
        default: 0.5
      budget_fraction:
        description: Frame budget of TSD-condensed datasets as a share of the full frame count; null keeps salient frames only.
        type: [number, "null"]
        exclusiveMinimum: 0
        maximum: 1
        default: 0.75
      margin:
        description: Frames added on each side of every salient interval (frames).
        type: integer
        minimum: 0
        default: 2
      chunk_frames:
        description: Length of the random baseline's contiguous chunks (frames).
        type: integer
        minimum: 1
        default: 16
      min_segment_frames:
        description: Kept segments shorter than this are dropped and counted (frames).
        type: integer
        minimum: 1
        default: 4
      valid_fraction:
        description: Share of source demos whose segments form mask/valid (a monitoring subset of mask/train).
        type: number
        minimum: 0
        maximum: 1
        default: 0.1
      seed:
        description: Seed of the subset draw, tie-breaking and random chunks (and of the expansion's held-out order and re-recording noise).
        type: integer
        minimum: 0
        default: 0
      transitional:
        description: >
          How the transitional frames of TSD-condensed datasets are chosen, up to the budget.
          random_chunks: random contiguous chunks (chunk_frames long) of the non-salient frames, drawn
          like the random baseline's, so no phase is dropped from every demo at once. decimated: every
          transit of every demo thinned evenly (frames kept at an even spacing, the same share of each
          transit), so no phase of any demo loses its coverage; its kept frames are mostly single, so it
          needs layout whole_demos or joined. The others grow outward, nearest first, from anchors:
          salient_and_ends (the salient frames and each demo's first and last frames),
          salient_and_start (salient and first frames), salient (salient frames only).
        type: string
        enum: [random_chunks, decimated, salient_and_ends, salient_and_start, salient]
        default: random_chunks
      layout:
        description: >
          How condensed (2) and random (1) datasets store their kept frames. segments: every kept
          run of frames is its own demo, so a training window's observations and actions stop at
          the run's ends (padded there). whole_demos: every source demo with a kept frame is stored
          whole, and only its kept frames may anchor a training window (be its last observation),
          so the windows are B3's windows anchored at the kept frames and their action sequences
          run on through dropped frames. joined: each source demo's kept frames, joined in order, are
          one shorter demo (the paper's "the same number of trajectories but fewer frames"); every
          frame keeps its own recorded action, windows run across the joins, and each frame's source
          frame is stored (data/<demo>/source_frames: a join is where it jumps). The frame counts are
          the kept frames in every layout; frames_read counts what training windows read (whole_demos:
          the dropped frames too). Runs shorter than min_segment_frames are dropped in segments only.
        type: string
        enum: [segments, whole_demos, joined]
        default: segments
      tasks:
        description: >
          Build settings of one task's datasets over the ones above (any of them but names and
          expansion), e.g. {transport: {budget_fraction: 0.843}}, the paper's share of Transport's
          frames (docs/datasets.md). Checked like the settings above.
        type: object
        propertyNames: {$ref: "#/properties/tasks/items"}
        additionalProperties: {type: object}
        default: {}
      expansion:
        description: >
          Budget of the expansion datasets (A3_expand_salient, A3_expand_full). The held-out demos
          (those not in A) are taken in a seeded order; the salient intervals of the first
          held_out_share of them are re-recorded (about one demo of simulation per interval), and
          A3_expand_full gets exactly as many frames of whole held-out demos.
        type: object
        additionalProperties: false
        default: {}
        properties:
          held_out_share:
            description: Share of the held-out demos whose salient intervals are re-recorded.
            type: number
            exclusiveMinimum: 0
            maximum: 1
            default: 1.0
          max_new_frames:
            description: Cap on the frames added to A3 (intervals that would exceed it are skipped); null = no cap.
            type: [integer, "null"]
            minimum: 1
            default: null
  images:
    description: >-
      Camera images rendered into the demos of a task whose policies see images (policy params
      observations: image), from each recorded state; the cameras are the policy's (policy params
      cameras).
    type: object
    additionalProperties: false
    default: {}
    properties:
      size:
        description: Side of the square images (pixels); at least the policy's crop_size.
        type: integer
        minimum: 16
        maximum: 512
        default: 84
  recordings:
    description: >
      Recorded LeRobot v3.0 datasets (your own robot's demonstrations), each under a name of your
      choice: TSD saliency, its figures and convergence, and every dataset of datasets.names but the
      expansion ones, written as LeRobot datasets, with their frame counts in
      tables/frames_recorded.csv. No policies (there is no simulator). `snakemake -j2 recordings`
      runs only these.
    type: object
    default: {}
    propertyNames:
      pattern: "^[A-Za-z0-9_.-]+$"
    additionalProperties:
      type: object
      additionalProperties: false
      required: [path, position]
      properties:
        path:
          description: The dataset folder (meta/info.json, meta/episodes, data, videos), relative to the working directory or absolute.
          type: string
        position:
          description: "The feature holding the end-effector position (m), NAME[:START:STOP], e.g. observation.state:0:3."
          type: string
        quaternion:
          description: The feature holding its orientation quaternion (x, y, z, w), for the DTW distance; null = none.
          type: [string, "null"]
          default: null
  policy:
    description: Diffusion Policy training and robosuite evaluation (stages 4-5).
    type: object
    additionalProperties: false
    default: {}
    properties:
      seeds:
        description: Training seeds of every (task, dataset) that seeds_by_dataset does not name.
        type: array
        minItems: 1
        uniqueItems: true
        items: {type: integer, minimum: 0}
        default: [0]
      datasets:
        description: >
          Datasets that get policies (trained and evaluated): those of datasets.names listed here;
          null: all of them. The others are still built and counted in the frame table.
        type: [array, "null"]
        uniqueItems: true
        items: {$ref: "#/properties/datasets/properties/names/items"}
        default: null
      seeds_by_dataset:
        description: >
          Training seeds of the datasets named here, in place of `seeds` (e.g. {B3: [0, 1, 2]}):
          several seeds where the comparisons need them, one elsewhere.
        type: object
        propertyNames: {$ref: "#/properties/datasets/properties/names/items"}
        additionalProperties:
          type: array
          minItems: 1
          uniqueItems: true
          items: {type: integer, minimum: 0}
        default: {}
      eval_seed:
        description: >
          Evaluation seed: episode i of every policy starts from the initial state of environment
          seed 10000 + i + 1000 * eval_seed, whatever its dataset and training seed, so that
          comparisons are paired episode by episode. 1000 is the recipe study's
          (benchmarks/recipe_study.py): recipes are chosen on it, never on the tables' seed.
        type: integer
        minimum: 0
        default: 0
      params:
        description: "PolicyConfig fields to override (src/policy/config.py), e.g. {train_steps: 1500} or {preset: paper}."
        type: object
        default: {}
      episodes:
        $ref: "#/$defs/episodes"
        description: Evaluation episodes per (task, dataset, seed).
        default: 50
      tasks:
        description: >
          Per-task settings: `params` are merged over policy.params for that task's trainings
          (e.g. {can: {params: {train_steps: 8000}}}), `episodes` replaces policy.episodes,
          `datasets` replaces policy.datasets ([]: no policies for that task).
        type: object
        propertyNames: {$ref: "#/properties/tasks/items"}
        additionalProperties:
          type: object
          additionalProperties: false
          properties:
            params:
              description: PolicyConfig fields for this task, over policy.params.
              type: object
              default: {}
            episodes:
              $ref: "#/$defs/episodes"
              description: Evaluation episodes per (dataset, seed) of this task.
            datasets:
              description: Datasets of this task that get policies, in place of policy.datasets.
              type: [array, "null"]
              uniqueItems: true
              items: {$ref: "#/properties/datasets/properties/names/items"}
        default: {}
      eval_workers:
        description: Worker processes of one evaluation (episodes are split over them; part of the result's identity).
        type: integer
        minimum: 1
        default: 2
      eval_max_steps:
        description: >
          Control steps (20 Hz) after which an evaluation episode ends as a failure; 0 = the task's
          own horizon (src/tsdcore/sim.py, Robomimic's). Part of the result's identity; shorter
          only to make smoke runs cheap, never for results.
        type: integer
        minimum: 0
        default: 0
