"""The built-in skill library: the skill programs in ``skills/``, their catalogue, the build.

``python -m reference_gen.library`` compiles the built-in references (``--check`` verifies the
shipped files are up to date).
"""
