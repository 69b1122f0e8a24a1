"""Variants of our one-step OT generator, on the default toy data and budget (5000 steps, lr 1e-3).

    python toy_flows/ablation_ours.py      # about 10 minutes on 2 CPU cores

plain-256 / plain-512: minibatch W2^2 without debiasing, OT batch 256 / 512; warm-plain-256: 1000 steps of
regression on the global OT plan's pairs, then 4000 plain steps; debiased-256: the method of run.py.
Prints W2 from the fixed x0 and from fresh noise for each.
"""

import time

import torch
import torch.nn.functional as F  # noqa: N812

from toy_flows.data import ToyData
from toy_flows.model import MLP
from toy_flows.optimal_transport import sample_plan, wasserstein
from toy_flows.pipeline import TrainConfig, _fit, generate_one_step, train_ot_generator


def plain_loss(model: MLP, data: ToyData, batch_size: int):
    def loss(g):
        z = torch.randn(batch_size, 2, generator=g)
        y = data.x1[torch.randint(len(data.x1), (batch_size,), generator=g)]
        out = generate_one_step(model, z)
        return F.mse_loss(out, sample_plan(out.detach(), y)[1])

    return loss


def global_plan_loss(model: MLP, data: ToyData, j_global: torch.Tensor):
    """Regression of g(x0[i]) on its partner x1[j_global[i]] under the global OT plan."""

    def loss(g):
        i = torch.randint(len(data.x0), (256,), generator=g)
        return F.mse_loss(generate_one_step(model, data.x0[i]), data.x1[j_global][i])

    return loss


def main() -> None:
    torch.set_num_threads(2)
    data = ToyData.make(0)
    _, _, j_global = sample_plan(data.x0, data.x1)
    for name in ("plain-256", "plain-512", "warm-plain-256", "debiased-256"):
        torch.manual_seed(0)
        model, start = MLP(0), time.perf_counter()
        if name == "debiased-256":
            train_ot_generator(model, data, TrainConfig(5000, 256))
        elif name == "warm-plain-256":
            _fit(model, global_plan_loss(model, data, j_global), TrainConfig(1000, 256), "warm start")
            _fit(model, plain_loss(model, data, 256), TrainConfig(4000, 256), name)
        else:
            batch = int(name.split("-")[1])
            _fit(model, plain_loss(model, data, batch), TrainConfig(5000, batch), name)
        with torch.no_grad():
            fixed = wasserstein(generate_one_step(model, data.x0), data.x1)
            fresh = wasserstein(generate_one_step(model, data.fresh_noise), data.x1)
        seconds = time.perf_counter() - start
        print(f"{name}: W2 fixed x0 {fixed:.3f}, fresh noise {fresh:.3f}, {seconds:.0f} s", flush=True)


if __name__ == "__main__":
    main()
