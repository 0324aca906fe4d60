"""Training backends for TS-LIF layers: one registry, one call signature.

>>> from spikerl import backends
>>> backends.available()
['bptt', 'slayer', 'stbp']

A backend is a callable ``(spikes [T,B,in], weight [out,in], bias [out] | None, neuron) ->
spikes [T,B,out]``. Register your own with :func:`register`; a :class:`~spikerl.SpikingMLP`
takes it by name. ``stbp`` and ``slayer`` also have a fused form (``torch.compile``: the same
spikes and gradient, faster), which ``compile=True`` picks (``SpikingMLP(..., compile=True)``,
``AgentConfig(compile=True)``).
"""

from spikerl.backends.bptt import bptt_layer
from spikerl.backends.registry import BackendRegistry, LayerBackend
from spikerl.backends.slayer import SlayerBackend, causal_kernel_matrix, tslif_kernel
from spikerl.backends.stbp import StbpBackend, stbp_current_grad, stbp_layer

REGISTRY = BackendRegistry()
REGISTRY.register("bptt", bptt_layer)
# the fused forms (torch.compile): same maths, compiled on first use
REGISTRY.register("stbp", stbp_layer, fused=StbpBackend(compiled=True))
REGISTRY.register("slayer", SlayerBackend(), fused=SlayerBackend(compiled=True))
REGISTRY.alias("stbp-compiled", "stbp")  # the names checkpoints made before compile=True store
REGISTRY.alias("slayer-compiled", "slayer")

register = REGISTRY.register
get = REGISTRY.get
canonical = REGISTRY.canonical
has_fused = REGISTRY.has_fused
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
    "canonical",
    "causal_kernel_matrix",
    "get",
    "has_fused",
    "own_surrogate",
    "register",
    "stbp_current_grad",
    "stbp_layer",
    "tslif_kernel",
    "unregister",
]
