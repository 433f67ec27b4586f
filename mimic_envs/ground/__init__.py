"""The ground layer: rotations, atomic file writes and gait timing, on numpy alone.

Every other package (robots, references, envs, trainers, reference_gen) may import it; it
imports nothing of the project.
"""
