"""Black-box policy search over Gaussian search distributions: MORE (dissertation §2.4.2) and a
CMA-ES baseline behind the same ask/tell interface (maximising reward)."""

from ._errors import SearchError
from ._gaussian import gaussian_entropy, gaussian_kl
from ._cmaes import CMAES
from ._config import check_search_config
from ._more import MORE
from ._surrogate import QuadraticFit, fit_quadratic

__all__ = [
    "CMAES",
    "MORE",
    "QuadraticFit",
    "SearchError",
    "check_search_config",
    "fit_quadratic",
    "gaussian_entropy",
    "gaussian_kl",
]
