"""The names of the engine plants (`--plant KIND`), light: the command-line parsers read them.

`make_plant` (model/factory.py) builds a plant from its kind; the FMU plant's kind is
FMU_PREFIX + the FMU's path; any other `package.module:factory` is a user's plant.
"""
LUMPED = 'lumped'          # the paper's stage one: the lumped head (model/physics.py)
DETAILED = 'detailed'      # stage two: the spatially resolved head (model/detailed/)
BUILTIN_PLANTS = (LUMPED, DETAILED)
FMU_PREFIX = 'fmu:'
PLANT_KINDS = BUILTIN_PLANTS + (f'{FMU_PREFIX}FILE.fmu',)
