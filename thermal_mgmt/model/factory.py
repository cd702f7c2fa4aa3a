"""`make_plant`: a plant from its kind (model/plant_kinds.py), the one place that knows them all.

Apart from the plant interface (model/plant.py) so that the implementations import the
interface and nothing imports back: the detailed plant and a user's factory are imported here
only when asked for.
"""
import importlib

from thermal_mgmt.errors import UserError
from thermal_mgmt.model.plant import LumpedPlant
from thermal_mgmt.model.plant_kinds import DETAILED, FMU_PREFIX, LUMPED, PLANT_KINDS

# imported by name, as a user's factory is: the model imports nothing outside it
FMU_FACTORY = 'thermal_mgmt.fmi.plant:make_fmu_plant'


def _import_factory(kind):
    module_name, _, attribute = kind.partition(':')
    try:
        factory = getattr(importlib.import_module(module_name), attribute)
    except (ImportError, AttributeError) as exc:
        raise UserError(f'plant "{kind}": cannot import it ({exc}); allowed: '
                        f'{", ".join(PLANT_KINDS)} or package.module:factory') from None
    return factory


def make_plant(config, kind=LUMPED, **options):
    """A plant of `kind`: 'lumped', 'detailed', 'fmu:FILE.fmu[:MAP.yaml]' or 'module:factory'.

    A factory is called as factory(config, **options); the detailed plant's options are those of
    `detailed.plant.DetailedPlant`.
    """
    if kind == LUMPED:
        if options:
            raise UserError(f'plant "{LUMPED}" takes no options '
                            f'(got {", ".join(sorted(options))})')
        return LumpedPlant(config)
    if kind == DETAILED:
        from thermal_mgmt.model.detailed.plant import DetailedPlant
        return DetailedPlant(config, **options)
    if kind.startswith(FMU_PREFIX):
        return _import_factory(FMU_FACTORY)(config, kind, **options)
    if ':' in kind:
        return _import_factory(kind)(config, **options)
    raise UserError(f'unknown plant "{kind}" (allowed: {", ".join(PLANT_KINDS)} or '
                    'package.module:factory)')
