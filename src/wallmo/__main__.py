"""``python -m wallmo``: the ``wallmo`` command."""
from wallmo.console import script

script()
