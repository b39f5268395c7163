"""CNN (1-D temporal UNet) Diffusion Policy on low-dimensional observations."""
