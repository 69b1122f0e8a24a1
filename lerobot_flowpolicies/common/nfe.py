"""Network function evaluations: the UNet calls a policy makes, counted by a forward hook."""

from torch import nn


class UnetCallCounter:
    """Counts the forward calls of `unet` (this plugin's or LeRobot's diffusion policy's) since the last reset."""

    def __init__(self, unet: nn.Module):
        self.calls = 0
        unet.register_forward_hook(self._count)

    def _count(self, module: nn.Module, args: tuple, output) -> None:
        self.calls += 1

    def reset(self) -> None:
        self.calls = 0
