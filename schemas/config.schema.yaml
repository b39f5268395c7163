$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  tsd-repro pipeline configuration. Validated (and defaults filled) before any job runs;
  unknown keys are errors.
type: object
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
    default: [lift, can, square]
  results_dir:
    description: Folder of every pipeline artifact (relative to the working directory).
    type: string
    default: results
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
            description: Override of the download host (mirrors, tests); null = the official one of the version.
            type: [string, "null"]
            default: null
          data_dir:
            description: Where downloaded files and their lock file (sizes, sha256) live.
            type: string
            default: data/robomimic
