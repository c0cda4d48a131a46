"""Learned primitive generators at run time: (step length k, single-support duration) -> primitive
parameters (paper sec. IV, ref. [4]).

One family behind one interface (:class:`~.base.Generator`), over step length alone (a 1-D
library: one duration) or over (k, ssp) (a 2-D library): ``linear`` (interpolation between
the library's entries, the baseline, :mod:`.linear`), ``gp`` (a Gaussian process around a
linear mean, :mod:`.gp`) and ``nn`` (a ReLU MLP, :mod:`.nn`), each on PCA components of the
parameters (:mod:`.pca`), one model per piece between the branch breaks.

NumPy only: ``linear`` fits here; ``gp`` and ``nn`` *predict* from stored arrays (the folder
format: :mod:`.files`), fitted offline in :mod:`learning.generators` (scikit-learn, torch), so
a saved generator loads and predicts without either installed (:func:`~.kinds.load_generator`).
"""

from crunner_gym.primitives.generators.base import Generator, OutOfRangeError, break_curves
from crunner_gym.primitives.generators.files import CorruptModelError
from crunner_gym.primitives.generators.kinds import KINDS, load_generator
from crunner_gym.primitives.generators.pca import choose_n_components

__all__ = ["KINDS", "CorruptModelError", "Generator", "OutOfRangeError", "break_curves", "choose_n_components",
           "load_generator"]
