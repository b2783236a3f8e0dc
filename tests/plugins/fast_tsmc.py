"""A plug-in surface with a gain of its own (the worked example of docs/architecture.md): the fast
terminal surface S = ė + α e + β sig(e)^λ, with the new gain α (``alpha``)."""

from jaxsmc import registry
from jaxsmc._schema import pos
from jaxsmc.contracts import Surface
from jaxsmc.control.gains import GainSpec
from jaxsmc.control.surfaces import TSMC


class FastTSMC(Surface):
    name = "fast_tsmc"
    GAINS = {
        "alpha": GainSpec(
            pos(6),
            bounds=(0.1, 100.0),
            default=1.0,
            doc=r"\alpha, the linear part of the fast terminal surface",
        )
    }

    def init(self, e, de, gains):
        return ()

    def __call__(self, e, de, state, gains, ops):
        S, corr, _ = TSMC()(e, de, state, gains, ops)
        return S + gains.alpha * e, corr - gains.alpha * de, ()


registry.register_surface(FastTSMC(), replace=True)
