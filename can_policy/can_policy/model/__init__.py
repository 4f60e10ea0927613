"""
The CAN modules: specs, checkpoints, the torch modules, numpy inference, shipped modules.

``inference`` and ``checkpoint`` import numpy and safetensors only, so a node can run a cascade
without torch.
"""
