"""The run folder's formats (history.csv, snapshot names, checkpoints, run records, locks,
merging): the public face of :mod:`granjax.io._runs`, part of the data layer
(:mod:`granjax.io`). Every public name of that module is a name of this one."""

from granjax.io._runs import *  # noqa: F403  (the module has no __all__: its public names)
from granjax.io._runs import __doc__ as _doc

__doc__ = f"{__doc__}\n\n{_doc}"
