"""Training backends for TS-LIF layers: one registry, one call signature.

>>> from spikerl import backends
>>> backends.available()
['bptt', 'slayer', 'slayer-compiled', 'stbp', 'stbp-compiled']

A backend is a callable ``(spikes [T,B,in], weight [out,in], bias [out] | None, neuron) ->
spikes [T,B,out]``. Register your own with :func:`register`; a :class:`~spikerl.SpikingMLP`
takes it by name.
"""

from spikerl.backends.bptt import bptt_layer
from spikerl.backends.registry import BackendRegistry, LayerBackend
from spikerl.backends.slayer import SlayerBackend, causal_kernel_matrix, tslif_kernel
from spikerl.backends.stbp import StbpBackend, stbp_current_grad, stbp_layer

REGISTRY = BackendRegistry()
REGISTRY.register("bptt", bptt_layer)
REGISTRY.register("stbp", stbp_layer)
REGISTRY.register("slayer", SlayerBackend())
# opt-in fused paths (torch.compile): same maths, compiled on first use
REGISTRY.register("stbp-compiled", StbpBackend(compiled=True))
REGISTRY.register("slayer-compiled", SlayerBackend(compiled=True))

register = REGISTRY.register
get = REGISTRY.get
unregister = REGISTRY.unregister
available = REGISTRY.available
own_surrogate = REGISTRY.own_surrogate

__all__ = [
    "REGISTRY",
    "BackendRegistry",
    "LayerBackend",
    "SlayerBackend",
    "StbpBackend",
    "available",
    "bptt_layer",
    "causal_kernel_matrix",
    "get",
    "own_surrogate",
    "register",
    "stbp_current_grad",
    "stbp_layer",
    "tslif_kernel",
    "unregister",
]
