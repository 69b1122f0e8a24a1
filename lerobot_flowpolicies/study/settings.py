"""The Push-T study's training runs and evaluated settings, defined once for the runner, the benchmark
and the figures. Overrides are policy-config fields; `policy_flags` turns them into lerobot CLI flags."""

import json
from pathlib import Path

# training run -> (policy type, config overrides); "{pairs}" is the reflow pairs table drawn from a checkpoint
# of the flow_unet run or of the run `REFLOW_TEACHERS` names (`reflow_source`), "{teacher}" that checkpoint, and
# "{<run>}" the final checkpoint of another study run of its training seed, "{<run>@<step>}" its checkpoint at that
# step (`study_inputs`)
TRAININGS: dict[str, tuple[str, dict]] = {
    "diffusion": ("diffusion", {}),
    "regression_unet": ("regression_unet", {}),
    "flow_unet": ("flow_unet", {}),
    # flow matching at the noise levels and weights of LeRobot diffusion's DDPM training (epsilon prediction,
    # squaredcos_cap_v2): is it the training times, not the sampler, that lets DDIM-10 keep DDPM-100's few far-off
    # failures where flow at K = 10 does not?
    "flow_unet_ddpm_times": ("flow_unet", {"time_distribution": "ddpm"}),
    "flow_unet_reflow": ("flow_unet", {"reflow_pairs_path": "{pairs}", "num_inference_steps": 1}),
    # the same student on pairs drawn by LeRobot's diffusion (DDIM-10 of DDPM-100's checkpoint): does a one-call
    # student take its teacher's network's behaviour on the starts where flow's fails far off?
    "flow_unet_reflow_ddpm": ("flow_unet", {"reflow_pairs_path": "{pairs}", "num_inference_steps": 1}),
    # reflow as Liu et al. run it: the student starts from its teacher's weights (lerobot-train's
    # pretrained_path) and is fine-tuned on the teacher's pairs
    "flow_unet_reflow_warm": (
        "flow_unet",
        {"reflow_pairs_path": "{pairs}", "pretrained_path": "{teacher}", "num_inference_steps": 1},
    ),
    "meanflow_unet": ("meanflow_unet", {}),
    "meanflow_unet_equal_wall": ("meanflow_unet", {}),
    # the MeanFlow paper's times: logit-normal(-0.4, 1) with data at 0, i.e. mean +0.4 here (the config's)
    "meanflow_unet_logit_normal": ("meanflow_unet", {"time_distribution": "logit_normal"}),
    "shortcut_unet": ("shortcut_unet", {}),
    # distribution-matching distillation: the generator starts from the shipped one-step student, the fake
    # network from the shipped flow_unet, which is also the teacher
    "dmd_unet": (
        "dmd_unet",
        {
            "teacher_path": "report/checkpoints/flow_unet",
            "generator_init_path": "report/checkpoints/flow_unet_reflow_warm",
        },
    ),
    # consistency distillation from the same start and teacher as dmd_unet, for as many steps
    "consistency_unet": (
        "consistency_unet",
        {
            "teacher_path": "report/checkpoints/flow_unet",
            "student_init_path": "report/checkpoints/flow_unet_reflow_warm",
        },
    ),
}
# the warm reflow recipe from flow at DDPM's times (`REFLOW_TEACHERS`); the student trains at uniform times (not its
# teacher's), so it learns the one step from t = 0 its teacher lacks
TRAININGS["flow_unet_reflow_warm_ddpm_times"] = TRAININGS["flow_unet_reflow_warm"]
# consistency distillation from the student of flow at DDPM's times, with that flow as its teacher: the recipe of
# consistency_unet on the pair whose ten-call teacher has the fewest far-off failures and whose student the most
# one-call successes
TRAININGS["consistency_unet_ddpm_times"] = (
    "consistency_unet",
    {"teacher_path": "{flow_unet_ddpm_times}", "student_init_path": "{flow_unet_reflow_warm_ddpm_times}"},
)
# the same within the 20,000-step budget: the teacher's 15,000-step checkpoint, from which a warm student of 3,000
# steps (on the same pairs) starts, then 2,000 consistency steps
TRAININGS["flow_unet_reflow_warm_ddpm_times_steps3000"] = TRAININGS["flow_unet_reflow_warm"]
TRAININGS["consistency_unet_ddpm_times_equal_budget"] = (
    "consistency_unet",
    {
        "teacher_path": "{flow_unet_ddpm_times@15000}",
        "student_init_path": "{flow_unet_reflow_warm_ddpm_times_steps3000}",
    },
)
# consistency distillation as Consistency Policy starts it, from the teacher's own weights (no reflow student):
# the teacher's 15,000-step checkpoint, then 5,000 consistency steps, within the budget
TRAININGS["consistency_unet_ddpm_times_from_teacher"] = (
    "consistency_unet",
    {"teacher_path": "{flow_unet_ddpm_times@15000}"},
)
# and the budget split the other way: the teacher's 10,000-step checkpoint, then 10,000 consistency steps
TRAININGS["consistency_unet_ddpm_times_from_teacher10000"] = (
    "consistency_unet",
    {"teacher_path": "{flow_unet_ddpm_times@10000}"},
)
# the same with LeRobot's diffusion (DDPM-100's checkpoint) as its teacher, its noise prediction read as a velocity
TRAININGS["consistency_unet_ddpm"] = (
    "consistency_unet",
    TRAININGS["consistency_unet"][1] | {"teacher_path": "report/checkpoints/diffusion"},
)
# distribution matching towards DDPM-100's distribution: LeRobot's diffusion as the teacher, its network (noise
# prediction, fitted with DDPM's loss) as the fake network's start
TRAININGS["dmd_unet_ddpm"] = ("dmd_unet", TRAININGS["dmd_unet"][1] | {"teacher_path": "report/checkpoints/diffusion"})
# the same with the squared error on its flow-matching rows (the mean velocity, not a median-like one)
TRAININGS["consistency_unet_mse"] = (
    "consistency_unet",
    TRAININGS["consistency_unet"][1] | {"flow_matching_loss": "mse"},
)
# One-Step Flow Policy (self-consistency and self-guidance, no teacher) from the same start and for as many steps,
# its midpoint range contracting over them and its self-guidance on from a quarter of them, when its
# unconditional velocity (condition dropout) has trained; and the same without self-guidance and its dropout
TRAININGS["ofp_unet"] = (
    "ofp_unet",
    {
        "student_init_path": "report/checkpoints/flow_unet_reflow_warm",
        "contraction_steps": 2000,
        "guidance_start_step": 500,
        "guidance_units": "velocity",
    },
)
TRAININGS["ofp_unet_no_guidance"] = (
    "ofp_unet",
    TRAININGS["ofp_unet"][1] | {"guidance_fraction": 0.0, "condition_dropout": 0.0},
)
# the guidance scale on the difference of the denoised chunks, not of the velocities (1 / (1 - t') times larger)
TRAININGS["ofp_unet_denoised"] = ("ofp_unet", TRAININGS["ofp_unet"][1] | {"guidance_units": "denoised"})
# and a tenth of its scale
TRAININGS["ofp_unet_denoised_scale0.1"] = (
    "ofp_unet",
    TRAININGS["ofp_unet_denoised"][1] | {"guidance_scale": 0.1},
)
OFP_RUNS = ("ofp_unet", "ofp_unet_no_guidance", "ofp_unet_denoised", "ofp_unet_denoised_scale0.1")
REFLOW_TEACHER = "flow_unet"
# reflow runs whose pairs another run's checkpoint draws (LeRobot's diffusion with DDIM, `draw_reflow_pairs`)
REFLOW_TEACHERS: dict[str, str] = {
    "flow_unet_reflow_ddpm": "diffusion",
    "flow_unet_reflow_warm_ddpm_times": "flow_unet_ddpm_times",
    "flow_unet_reflow_warm_ddpm_times_steps3000": "flow_unet_ddpm_times",
}
# reflow run -> the fraction of the budget at which the teacher checkpoint is taken; a run that starts from
# the teacher's weights trains for the rest of the budget, so that teacher and student steps add up to it, unless
# `OWN_STEPS` gives it its own
REFLOW_TEACHER_FRACTION: dict[str, float] = {
    "flow_unet_reflow": 1.0,
    "flow_unet_reflow_ddpm": 1.0,
    "flow_unet_reflow_warm": 0.75,
    "flow_unet_reflow_warm_ddpm_times": 0.75,
    "flow_unet_reflow_warm_ddpm_times_steps3000": 0.75,
}
# runs trained for fewer steps than the budget, so that their training costs the wall time of the run named
# here at the full budget: steps = budget x (that run's step time / this run's), both from one benchmark
EQUAL_WALL: dict[str, tuple[str, str]] = {
    "meanflow_unet_equal_wall": ("diffusion_ddpm100", "meanflow_unet_k1"),
}
# runs that start from trained checkpoints and train for a number of steps of their own, not the budget
OWN_STEPS: dict[str, int] = {
    "flow_unet_reflow_warm_ddpm_times_steps3000": 3000,
    "consistency_unet_ddpm_times_from_teacher": 5000,
    "consistency_unet_ddpm_times_from_teacher10000": 10000,
    **{
        run: 2000
        for run in (
            "dmd_unet",
            "dmd_unet_ddpm",
            "consistency_unet",
            "consistency_unet_mse",
            "consistency_unet_ddpm",
            "consistency_unet_ddpm_times",
            "consistency_unet_ddpm_times_equal_budget",
            *OFP_RUNS,
        )
    },
}
# evaluated setting -> (training run, eval-time config overrides of the same checkpoint)
SETTINGS: dict[str, tuple[str, dict]] = {
    "diffusion_ddpm100": ("diffusion", {"num_inference_steps": 100}),
    "diffusion_ddim10": ("diffusion", {"noise_scheduler_type": "DDIM", "num_inference_steps": 10}),
    **{
        f"diffusion_ddim{k}": ("diffusion", {"noise_scheduler_type": "DDIM", "num_inference_steps": k})
        for k in (1, 2, 4)
    },
    "regression_unet": ("regression_unet", {}),
    "flow_unet_k1": ("flow_unet", {"num_inference_steps": 1}),
    "flow_unet_k2": ("flow_unet", {"num_inference_steps": 2}),
    "flow_unet_k4": ("flow_unet", {"num_inference_steps": 4}),
    "flow_unet_k10": ("flow_unet", {"num_inference_steps": 10}),
    # the prior noise's temperature (std) at sampling time: does a one-step policy gain from wider randomness,
    # does the ten-step one lose from narrower?
    "flow_unet_k1_temperature2": ("flow_unet", {"num_inference_steps": 1, "sampling_temperature": 2.0}),
    "flow_unet_k10_temperature0.5": ("flow_unet", {"num_inference_steps": 10, "sampling_temperature": 0.5}),
    **{f"flow_unet_ddpm_times_k{k}": ("flow_unet_ddpm_times", {"num_inference_steps": k}) for k in (1, 2, 4, 10)},
    "flow_unet_k1_temperature0.5": ("flow_unet", {"num_inference_steps": 1, "sampling_temperature": 0.5}),
    "flow_unet_reflow_k1": ("flow_unet_reflow", {"num_inference_steps": 1}),
    "flow_unet_reflow_ddpm_k1": ("flow_unet_reflow_ddpm", {"num_inference_steps": 1}),
    "flow_unet_reflow_warm_k1": ("flow_unet_reflow_warm", {"num_inference_steps": 1}),
    # the one-step finalist's temperature sweep, down to a deterministic policy (T = 0: no randomness at all)
    **{
        f"flow_unet_reflow_warm_k1_temperature{t}": (
            "flow_unet_reflow_warm",
            {"num_inference_steps": 1, "sampling_temperature": t},
        )
        for t in (0.5, 0.25, 0)
    },
    # the student of flow at DDPM's times, at the shipped student's temperature and with its options
    **{
        f"flow_unet_reflow_warm_ddpm_times_k1{name}": (
            "flow_unet_reflow_warm_ddpm_times",
            {"num_inference_steps": 1, "sampling_temperature": t} | options,
        )
        for name, t, options in [
            ("", 1.0, {}),
            ("_temperature0.5", 0.5, {}),
            (
                "_temperature0.5_chained0.25_stall0.08_stallcandidates16",
                0.5,
                {"chain_time": 0.25, "stall_distance": 0.08, "stall_candidates": 16},
            ),
        ]
    },
    # replanning: the one-step student executes 4 or 1 of its 16 actions (n_action_steps) before the next call
    "flow_unet_reflow_warm_k1_actions4": ("flow_unet_reflow_warm", {"num_inference_steps": 1, "n_action_steps": 4}),
    "flow_unet_reflow_warm_k1_actions1": ("flow_unet_reflow_warm", {"num_inference_steps": 1, "n_action_steps": 1}),
    "meanflow_unet_k1": ("meanflow_unet", {"num_inference_steps": 1}),
    "meanflow_unet_equal_wall_k1": ("meanflow_unet_equal_wall", {"num_inference_steps": 1}),
    "meanflow_unet_logit_normal_k1": ("meanflow_unet_logit_normal", {"num_inference_steps": 1}),
    **{f"shortcut_unet_k{k}": ("shortcut_unet", {"num_inference_steps": k}) for k in (1, 2, 4)},
    "shortcut_unet_k1_temperature0.5": ("shortcut_unet", {"num_inference_steps": 1, "sampling_temperature": 0.5}),
    "dmd_unet_k1": ("dmd_unet", {}),
    "dmd_unet_k1_temperature0.5": ("dmd_unet", {"sampling_temperature": 0.5}),
    "dmd_unet_ddpm_k1": ("dmd_unet_ddpm", {}),
    "dmd_unet_ddpm_k1_temperature0.5": ("dmd_unet_ddpm", {"sampling_temperature": 0.5}),
    **{f"consistency_unet_k{k}": ("consistency_unet", {"num_inference_steps": k}) for k in (1, 2)},
    "consistency_unet_k1_temperature0.5": ("consistency_unet", {"sampling_temperature": 0.5}),
    # chained sampling (flow_unet's chain_time t0): each chunk after an episode's first starts at
    # time t0 from the previous chunk moved onto its times, for the one-call student at temperatures 0.5, 0.75 and
    # 1 and for flow_unet at one call
    **{
        f"flow_unet_reflow_warm_k1_temperature0.5_chained{t}": (
            "flow_unet_reflow_warm",
            {"num_inference_steps": 1, "sampling_temperature": 0.5, "chain_time": t},
        )
        for t in (0.25, 0.5, 0.75)
    },
    **{
        f"flow_unet_reflow_warm_k1_chained{t}": ("flow_unet_reflow_warm", {"num_inference_steps": 1, "chain_time": t})
        for t in (0.25, 0.5, 0.75)
    },
    # restart after a stall (flow_unet's stall_distance, in the normalised robot state: on Push-T 0.02 is about
    # 5 px of the agent's 512): the chained student's chunk after one in which its agent barely moved is drawn
    # afresh, at temperature 1 from t = 0
    **{
        f"flow_unet_reflow_warm_k1_temperature0.5_chained0.25_stall{d}": (
            "flow_unet_reflow_warm",
            {"num_inference_steps": 1, "sampling_temperature": 0.5, "chain_time": 0.25, "stall_distance": d},
        )
        for d in (0.02, 0.04, 0.08, 0.16)
    },
    "flow_unet_reflow_warm_k1_temperature0.75_chained0.25": (
        "flow_unet_reflow_warm",
        {"num_inference_steps": 1, "sampling_temperature": 0.75, "chain_time": 0.25},
    ),
    # replanning with chained chunks: 4 of the 16 actions executed before the next call
    **{
        f"flow_unet_reflow_warm_k1{temperature}_chained0.25_actions4": (
            "flow_unet_reflow_warm",
            {"num_inference_steps": 1, "chain_time": 0.25, "n_action_steps": 4} | overrides,
        )
        for temperature, overrides in [("", {}), ("_temperature0.5", {"sampling_temperature": 0.5})]
    },
    **{
        f"flow_unet_k1_chained{t}": ("flow_unet", {"num_inference_steps": 1, "chain_time": t})
        for t in (0.25, 0.5, 0.75, 0.9)
    },
    # flow at DDPM's times, chained at flow_unet's t0 and, as its one step from there ends short, at others
    **{
        f"flow_unet_ddpm_times_k1_chained{t}": ("flow_unet_ddpm_times", {"num_inference_steps": 1, "chain_time": t})
        for t in (0.5, 0.75, 0.9)
    },
    # the student of diffusion's pairs chained at the warm student's t0 and at flow_unet's
    **{
        f"flow_unet_reflow_ddpm_k1_chained{t}": ("flow_unet_reflow_ddpm", {"num_inference_steps": 1, "chain_time": t})
        for t in (0.25, 0.75)
    },
    # chained sampling of the consistency student at one call: its jump u(z, t0, 1) from the chained start
    **{
        f"consistency_unet_k1_chained{t}": ("consistency_unet", {"num_inference_steps": 1, "chain_time": t})
        for t in (0.25, 0.5, 0.75, 0.9)
    },
    # and at the screen's best t0, at lower temperatures (as the chained flow student gains success at T = 0.5)
    **{
        f"consistency_unet_k1_temperature{t}_chained0.75": (
            "consistency_unet",
            {"num_inference_steps": 1, "sampling_temperature": t, "chain_time": 0.75},
        )
        for t in (0.5, 0.75)
    },
    # and restarted after a stall at the flow student's d
    "consistency_unet_k1_chained0.75_stall0.08": (
        "consistency_unet",
        {"num_inference_steps": 1, "chain_time": 0.75, "stall_distance": 0.08},
    ),
    # the consistency student of the diffusion teacher: one and two jumps, and chained at the other's t0s
    **{f"consistency_unet_ddpm_k{k}": ("consistency_unet_ddpm", {"num_inference_steps": k}) for k in (1, 2)},
    **{
        f"consistency_unet_ddpm_k1_chained{t}": ("consistency_unet_ddpm", {"num_inference_steps": 1, "chain_time": t})
        for t in (0.5, 0.75)
    },
    # the consistency student from flow at DDPM's times: one and two jumps, and chained at consistency_unet's t0
    # without and with candidates after a stall
    **{
        f"consistency_unet_ddpm_times_k{k}": ("consistency_unet_ddpm_times", {"num_inference_steps": k}) for k in (1, 2)
    },
    "consistency_unet_ddpm_times_k1_chained0.75": (
        "consistency_unet_ddpm_times",
        {"num_inference_steps": 1, "chain_time": 0.75},
    ),
    # and within the budget: its 3,000-step student with the shipped student's options, itself chained at t0 = 0.75
    "flow_unet_reflow_warm_ddpm_times_steps3000_k1_temperature0.5_chained0.25_stall0.08_stallcandidates16": (
        "flow_unet_reflow_warm_ddpm_times_steps3000",
        {"num_inference_steps": 1, "sampling_temperature": 0.5, "chain_time": 0.25}
        | {"stall_distance": 0.08, "stall_candidates": 16},
    ),
    "consistency_unet_ddpm_times_equal_budget_k1_chained0.75": (
        "consistency_unet_ddpm_times_equal_budget",
        {"num_inference_steps": 1, "chain_time": 0.75},
    ),
    # and from its teacher's 15,000-step weights: one jump, at temperature 0.5, and chained at consistency_unet's t0
    # and lower ones
    "consistency_unet_ddpm_times_from_teacher_k1": (
        "consistency_unet_ddpm_times_from_teacher",
        {"num_inference_steps": 1},
    ),
    "consistency_unet_ddpm_times_from_teacher_k1_temperature0.5": (
        "consistency_unet_ddpm_times_from_teacher",
        {"num_inference_steps": 1, "sampling_temperature": 0.5},
    ),
    **{
        f"consistency_unet_ddpm_times_from_teacher_k1_chained{t}": (
            "consistency_unet_ddpm_times_from_teacher",
            {"num_inference_steps": 1, "chain_time": t},
        )
        for t in (0.25, 0.5, 0.75)
    },
    # and from its 10,000-step weights: one jump, and chained at t0 = 0.25 and 0.75
    "consistency_unet_ddpm_times_from_teacher10000_k1": (
        "consistency_unet_ddpm_times_from_teacher10000",
        {"num_inference_steps": 1},
    ),
    **{
        f"consistency_unet_ddpm_times_from_teacher10000_k1_chained{t}": (
            "consistency_unet_ddpm_times_from_teacher10000",
            {"num_inference_steps": 1, "chain_time": t},
        )
        for t in (0.25, 0.75)
    },
    # the consistency student with the squared error on its flow-matching rows
    **{f"consistency_unet_mse_k{k}": ("consistency_unet_mse", {"num_inference_steps": k}) for k in (1, 2)},
    **{
        f"consistency_unet_mse_k1_chained{t}": ("consistency_unet_mse", {"num_inference_steps": 1, "chain_time": t})
        for t in (0.5, 0.75)
    },
    # One-Step Flow Policy with self-guidance in either units and without it, and from OFP's warm start (chained at
    # its t_w = 0.15)
    **{f"{run}_k{k}": (run, {"num_inference_steps": k}) for run in OFP_RUNS for k in (1, 2)},
    **{f"{run}_k1_chained0.15": (run, {"num_inference_steps": 1, "chain_time": 0.15}) for run in OFP_RUNS},
}
# correlated prior noise (noise_correlation rho): each chunk's noise on the times it shares with the previous
# chunk is rho (the previous chunk's) + sqrt(1 - rho^2) (fresh), for the one-call student (as shipped, and
# unchained), flow_unet at one call and the consistency student chained
CORRELATED_BASES = (
    "flow_unet_reflow_warm_k1_temperature0.5_chained0.25_stall0.08",
    "flow_unet_reflow_warm_k1_temperature0.5",
    "flow_unet_k1",
    "consistency_unet_k1_chained0.75",
)
SETTINGS.update(
    {
        f"{base}_correlated{rho}": (SETTINGS[base][0], SETTINGS[base][1] | {"noise_correlation": float(rho)})
        for base in CORRELATED_BASES
        for rho in (0.5, 1)
    }
)
# candidates per chunk (num_candidates N): N draws as one batch, the densest kept, for the one-call student (as
# shipped, chained at T = 1 and unchained at T = 1) and flow_unet at one call; as shipped also with 4
CANDIDATE_BASES = (
    "flow_unet_reflow_warm_k1_temperature0.5_chained0.25_stall0.08",
    "flow_unet_reflow_warm_k1_chained0.25",
    "flow_unet_reflow_warm_k1",
    "flow_unet_k1",
)
SETTINGS.update(
    {
        f"{base}_candidates{n}": (SETTINGS[base][0], SETTINGS[base][1] | {"num_candidates": n})
        for base in CANDIDATE_BASES
        for n in ((4, 16) if base == CANDIDATE_BASES[0] else (16,))
    }
)
# candidates after a stall (stall_candidates M): a chunk drawn after a stall is the farthest-travelling of M, for
# the restarted student at M = 4, 16 and 64, and at M = 16 for the same student chained and restarted at T = 0.75
# and 1, for flow_unet at one call, chained at its t0 = 0.75 and restarted at the same d (and with M = 1), and for
# the consistency student chained at its t0 = 0.75 (the highest average max reward of the one-call settings), the
# student of diffusion's pairs chained at flow_unet's t0, flow at DDPM's times chained at each of its t0, and the
# consistency students started from their teacher's weights, unchained and chained
STALL_CANDIDATES = {  # setting -> M
    "flow_unet_reflow_warm_k1_temperature0.5_chained0.25": (4, 16, 64),
    "flow_unet_reflow_warm_k1_temperature0.75_chained0.25": (16,),
    "flow_unet_reflow_warm_k1_chained0.25": (16,),
    "flow_unet_k1_chained0.75": (1, 16),
    **{f"flow_unet_ddpm_times_k1_chained{t}": (16,) for t in (0.5, 0.75, 0.9)},
    "consistency_unet_k1_chained0.75": (16,),
    "consistency_unet_ddpm_times_k1_chained0.75": (16,),
    "consistency_unet_ddpm_times_equal_budget_k1_chained0.75": (16,),
    **{f"consistency_unet_ddpm_times_from_teacher_k1{c}": (16,) for c in ("", "_chained0.25", "_chained0.75")},
    **{f"consistency_unet_ddpm_times_from_teacher10000_k1_chained{t}": (16,) for t in (0.25, 0.75)},
    "flow_unet_reflow_ddpm_k1_chained0.75": (16,),
}
SETTINGS.update(
    {
        f"{base}_stall0.08" + (f"_stallcandidates{m}" if m > 1 else ""): (
            SETTINGS[base][0],
            SETTINGS[base][1] | {"stall_distance": 0.08, "stall_candidates": m},
        )
        for base, counts in STALL_CANDIDATES.items()
        for m in counts
    }
)

# settings evaluated once more at their final checkpoint on LARGE_EVAL_EPISODES episodes (the env seeds of the
# 100-episode evaluation and 400 more): every setting of the summary table, i.e. diffusion's samplers, regression, flow
# at 1, 2, 4 and 10 steps, the one-step finalists (the warm-started student at temperatures 1 to 0, the cold reflow
# student of flow's pairs and of diffusion's, MeanFlow), the shortcut model, the distribution-matching and consistency
# students (the latter's best one-call setting on the screen, and two calls), chained sampling's best t0 on the
# 100-episode screen for flow_unet and the consistency student at one call and for the student at each temperature, the
# chained student's best stall distance on that screen, and OFP's best one-call setting there (self-consistency alone,
# from its warm start) with the setting it changes, the shipped student's best correlated noise there, the best two
# candidate settings there and the best two of candidates after a stall
LARGE_EVAL_EPISODES = 500
LARGE_EVAL_PREFIX = f"episodes{LARGE_EVAL_EPISODES}_"  # of their result files: episodes500_step_<N>.json
LARGE_EVAL = (
    "diffusion_ddpm100",
    "diffusion_ddim10",
    "diffusion_ddim1",
    "diffusion_ddim2",
    "diffusion_ddim4",
    "regression_unet",
    "flow_unet_k10",
    "flow_unet_k10_temperature0.5",
    "flow_unet_k1",
    "flow_unet_k1_temperature0.5",
    "flow_unet_k2",
    "flow_unet_k4",
    "flow_unet_reflow_k1",
    "flow_unet_reflow_ddpm_k1",
    "flow_unet_reflow_warm_k1",
    "flow_unet_reflow_warm_k1_temperature0.5",
    "flow_unet_reflow_warm_k1_temperature0.25",
    "flow_unet_reflow_warm_k1_temperature0",
    "meanflow_unet_k1",
    "dmd_unet_k1",
    "dmd_unet_k1_temperature0.5",
    "consistency_unet_k1",
    "consistency_unet_k2",
    "consistency_unet_k1_chained0.75",
    "flow_unet_reflow_warm_k1_temperature0.5_chained0.25",
    "flow_unet_k1_chained0.75",
    "flow_unet_reflow_warm_k1_chained0.25",
    "flow_unet_reflow_warm_k1_temperature0.75_chained0.25",
    "flow_unet_reflow_warm_k1_temperature0.5_chained0.25_stall0.08",
    "shortcut_unet_k1",
    "shortcut_unet_k1_temperature0.5",
    "shortcut_unet_k2",
    "ofp_unet_no_guidance_k1",
    "ofp_unet_no_guidance_k1_chained0.15",
    "flow_unet_reflow_warm_k1_temperature0.5_chained0.25_stall0.08_correlated1",
    "flow_unet_reflow_warm_k1_temperature0.5_chained0.25_stall0.08_candidates16",
    "flow_unet_reflow_warm_k1_chained0.25_candidates16",
    "flow_unet_reflow_warm_k1_temperature0.5_chained0.25_stall0.08_stallcandidates16",
    "flow_unet_k1_chained0.75_stall0.08_stallcandidates16",
    # flow at DDPM's times at ten calls and with flow_unet's one-call options, and its warm student with the shipped
    # student's (each set before its screen)
    "flow_unet_ddpm_times_k10",
    "flow_unet_ddpm_times_k1_chained0.75_stall0.08_stallcandidates16",
    "flow_unet_reflow_warm_ddpm_times_k1_temperature0.5_chained0.25_stall0.08_stallcandidates16",
    # the consistency student from flow at DDPM's times at consistency_unet's one-call setting (set before its screen),
    # with candidates after a stall (its screen's best), and consistency_unet's student with the same, its teacher aside
    "consistency_unet_ddpm_times_k1_chained0.75",
    "consistency_unet_ddpm_times_k1_chained0.75_stall0.08_stallcandidates16",
    "consistency_unet_k1_chained0.75_stall0.08_stallcandidates16",
    # and its setting within the budget (set before its screen)
    "consistency_unet_ddpm_times_equal_budget_k1_chained0.75_stall0.08_stallcandidates16",
    # and the one started from its teacher's weights (set before its screen), and its screen's best
    "consistency_unet_ddpm_times_from_teacher_k1_chained0.75_stall0.08_stallcandidates16",
    "consistency_unet_ddpm_times_from_teacher_k1_chained0.25",
    # and the one with the budget split the other way (set before its screen)
    "consistency_unet_ddpm_times_from_teacher10000_k1_chained0.75_stall0.08_stallcandidates16",
)


def nfe(setting: str) -> int:
    """Network calls per action chunk of `setting`: its `num_inference_steps`, else 1 (regression)."""
    return SETTINGS[setting][1].get("num_inference_steps", 1)


REFERENCE = "diffusion_ddpm100"  # what the paired tables compare every setting with

# every run trains with TRAINING_SEED; the runs and settings of SEEDED repeat with each of EXTRA_SEEDS
# (`seeded`): DDPM-100, the one-call finalists, flow_unet's own network chained with candidates after a stall and
# the warm-started student (with a teacher of the same seed), flow at DDPM's times at ten calls, its warm student
# with the shipped student's options, the consistency student of both at its screen's best one-call setting and the
# consistency student from the teacher's own weights within the budget at the setting chosen before its screen
TRAINING_SEED = 1000
EXTRA_SEEDS = (1001, 1002)
TRAINING_SEEDS = (TRAINING_SEED, *EXTRA_SEEDS)
SEEDED = {
    "diffusion": ("diffusion_ddpm100",),
    REFLOW_TEACHER: (
        "flow_unet_k10",
        "flow_unet_k1_chained0.75",
        "flow_unet_k1_chained0.75_stall0.08_stallcandidates16",
    ),
    "flow_unet_reflow_warm": (
        "flow_unet_reflow_warm_k1_temperature0.5",
        "flow_unet_reflow_warm_k1_temperature0.5_chained0.25",
        "flow_unet_reflow_warm_k1_temperature0.5_chained0.25_stall0.08",
        "flow_unet_reflow_warm_k1_temperature0.5_chained0.25_stall0.08_stallcandidates16",
    ),
    "flow_unet_ddpm_times": ("flow_unet_ddpm_times_k10",),
    "flow_unet_reflow_warm_ddpm_times": (
        "flow_unet_reflow_warm_ddpm_times_k1_temperature0.5_chained0.25_stall0.08_stallcandidates16",
    ),
    "consistency_unet_ddpm_times": ("consistency_unet_ddpm_times_k1_chained0.75_stall0.08_stallcandidates16",),
    "consistency_unet_ddpm_times_from_teacher": (
        "consistency_unet_ddpm_times_from_teacher_k1_chained0.75_stall0.08_stallcandidates16",
    ),
}


def seeded(run: str, seed: int) -> str:
    """The training run `run` repeated with `seed`: "diffusion", 1001 -> "diffusion_seed1001" (`run` itself
    for TRAINING_SEED)."""
    return run if seed == TRAINING_SEED else f"{run}_seed{seed}"


def seeded_setting(setting: str, seed: int) -> str:
    """The setting `setting` of the run trained with `seed`: "diffusion_ddpm100" -> "diffusion_seed1001_ddpm100"
    (`setting` itself for TRAINING_SEED)."""
    run = SETTINGS[setting][0]
    return seeded(run, seed) + setting.removeprefix(run)


REPEATS: dict[str, tuple[str, int]] = {seeded(run, seed): (run, seed) for run in SEEDED for seed in EXTRA_SEEDS}
"""Each extra-seed training run -> (the run it repeats, its seed)."""
TRAININGS.update({run: TRAININGS[base] for run, (base, _) in REPEATS.items()})
SETTINGS.update(
    {
        seeded_setting(setting, seed): (seeded(run, seed), SETTINGS[setting][1])
        for run, names in SEEDED.items()
        for setting in names
        for seed in EXTRA_SEEDS
    }
)

# settings that change only how a trained checkpoint samples (the options of `ChainedSamplingConfig`), added after
# its training: evaluated at its final checkpoint alone (no learning curve), from the shipped copy where the
# study's own is gone
EPISODE_SAMPLING_OPTIONS = ("chain_time", "stall_distance", "noise_correlation", "num_candidates", "stall_candidates")
FINAL_ONLY = tuple(
    setting for setting, (_, overrides) in SETTINGS.items() if any(key in overrides for key in EPISODE_SAMPLING_OPTIONS)
)

# the one-call finalists' other seeds on 500 episodes too, each paired with DDPM-100 of its own seed: each
# one-call setting of SEEDED, DDPM-100 and flow at DDPM's times at ten calls
SEEDED_LARGE_EVAL = tuple(
    seeded_setting(setting, seed)
    for names in SEEDED.values()
    for setting in names
    if nfe(setting) == 1 or setting in (REFERENCE, "flow_unet_ddpm_times_k10")
    for seed in EXTRA_SEEDS
)
LARGE_EVAL += SEEDED_LARGE_EVAL


def base_run(run: str) -> str:
    """The run that `run` repeats with another training seed, else `run` itself."""
    return REPEATS.get(run, (run, TRAINING_SEED))[0]


def training_seed(run: str) -> int:
    return REPEATS.get(run, (run, TRAINING_SEED))[1]


def reflow_source(run: str, budget: int) -> tuple[str, int]:
    """(teacher run, step): the checkpoint that draws the reflow run `run`'s pairs and gives a warm-started
    run its first weights. The teacher is `REFLOW_TEACHERS`' (else `REFLOW_TEACHER`) trained with `run`'s seed."""
    teacher = seeded(REFLOW_TEACHERS.get(base_run(run), REFLOW_TEACHER), training_seed(run))
    return teacher, round(budget * REFLOW_TEACHER_FRACTION[base_run(run)])


# shipped checkpoint's run -> the setting whose evaluation-time overrides its config holds as defaults, chosen on
# the 100-episode screen (env seeds 100000-100099), and why
SHIPPED_DEFAULTS: dict[str, tuple[str, str]] = {
    "diffusion": (
        "diffusion_ddpm100",
        "DDPM with 100 steps, LeRobot's default and the study's reference: the highest average max reward of its "
        "samplers on the screen; DDIM with 10 steps had more successes there",
    ),
    "flow_unet": (
        "flow_unet_k10",
        "K = 10 at temperature 1: the highest average max reward of its settings on the screen; temperature 0.5 "
        "had more successes there but a lower reward",
    ),
    "flow_unet_reflow_warm": (
        "flow_unet_reflow_warm_k1_temperature0.5_chained0.25_stall0.08_stallcandidates16",
        "one call at temperature 0.5, each chunk after an episode's first started at t0 = 0.25 from the previous "
        "chunk (chained sampling), and where the agent moved less than 0.08 (normalised) since the previous chunk "
        "drawn afresh, 16 times in the same call, the draw whose executed actions travel farthest kept: the most "
        "successes of its settings on the screen",
    ),
    "consistency_unet_ddpm_times": (
        "consistency_unet_ddpm_times_k1_chained0.75_stall0.08_stallcandidates16",
        "one jump, each chunk after an episode's first started at t0 = 0.75 from the previous chunk (chained "
        "sampling), and where the agent moved less than 0.08 (normalised) since the previous chunk drawn afresh, 16 "
        "times in the same call, the draw whose executed actions travel farthest kept: the most successes of its "
        "settings on the screen",
    ),
}


def as_trained(run: str, overrides: dict, trained_policy: dict) -> dict:
    """`overrides` for `run`'s shipped checkpoint, whose config holds its `SHIPPED_DEFAULTS` setting's overrides
    as defaults: each of those the setting does not set goes back to its trained value (`trained_policy`: the
    train config's policy fields)."""
    defaults = SETTINGS[SHIPPED_DEFAULTS[run][0]][1] if run in SHIPPED_DEFAULTS else {}
    return overrides | {key: trained_policy[key] for key in defaults if key not in overrides}


def policy_flags(overrides: dict) -> list[str]:
    """{"num_inference_steps": 1} -> ["--policy.num_inference_steps=1"]."""
    return [f"--policy.{key}={value}" for key, value in overrides.items()]


def checkpoint(work_dir: Path, run: str, step: int) -> Path:
    """The pretrained_model folder lerobot-train saved for `run` at `step` under `work_dir`."""
    return work_dir / run / "checkpoints" / f"{step:06d}" / "pretrained_model"


SHIPPED_CHECKPOINTS = "report/checkpoints/"  # the exporter's folder: report/checkpoints/<run>


def study_inputs(run: str) -> dict[str, tuple[str, int | None]]:
    """Each config field of `run` set to "{<name>}" or "{<name>@<step>}" (a teacher, first weights) -> (the study
    run whose checkpoint fills it, i.e. the run `name` trained with `run`'s seed; that step, or None for its final
    one)."""
    inputs = {}
    for field, value in TRAININGS[run][1].items():
        if not (isinstance(value, str) and value.startswith("{")) or value in ("{pairs}", "{teacher}"):
            continue  # not a placeholder, or the reflow run's own (`reflow_source`)
        name, _, step = value[1:-1].partition("@")
        source = seeded(name, training_seed(run))
        if source not in TRAININGS:
            raise ValueError(f"{run}'s config names {value}, but the study has no run {source}")
        inputs[field] = (source, int(step) if step else None)
    return inputs


def builds_on(run: str) -> tuple[tuple[str, int | None], ...]:
    """(run, step, or None for all of it) of each run whose checkpoint `run`'s config names (a teacher, a
    generator's first weights), shipped (its final one) or the study's own (`study_inputs`): its training up to
    there is part of `run`'s cost."""
    paths = [v for v in TRAININGS[run][1].values() if isinstance(v, str) and v.startswith(SHIPPED_CHECKPOINTS)]
    shipped = tuple((path.removeprefix(SHIPPED_CHECKPOINTS), None) for path in paths)
    return shipped + tuple(study_inputs(run).values())


def warm_started(run: str) -> bool:
    """Whether `run` starts from its reflow teacher's weights."""
    return "{teacher}" in TRAININGS[run][1].values()


BENCHMARK = "report/results/benchmark_cpu.json"  # scripts/benchmark_policies.py's step times and latencies


def read_benchmark(repo: Path) -> dict:
    """The checkout `repo`'s benchmark (`BENCHMARK`), or one without rows where it has none."""
    path = repo / BENCHMARK
    return json.loads(path.read_text()) if path.exists() else {"rows": []}


def run_steps(run: str, budget: int, benchmark: dict) -> int:
    """The training steps of `run` (or of the run it repeats with another seed): an `OWN_STEPS` run's own; a
    warm-started run's, what its teacher left of the budget; an `EQUAL_WALL` run's, the budget scaled by the
    benchmark's (report/results/benchmark_cpu.json) train step times, to the nearest 100; else the budget."""
    if base_run(run) in OWN_STEPS:
        return OWN_STEPS[base_run(run)]
    if warm_started(run):
        return budget - reflow_source(run, budget)[1]
    if run not in EQUAL_WALL:
        return budget
    reference, own = EQUAL_WALL[run]
    step_s = {row["setting"]: row["train_step_s"] for row in benchmark["rows"]}
    if reference not in step_s or own not in step_s:
        raise ValueError(f"{run} needs the step times of {reference} and {own}: run scripts/benchmark_policies.py")
    return round(budget * step_s[reference] / step_s[own] / 100) * 100


def check_chain(run: str, below: tuple[str, ...] = ()) -> None:
    """Raise ValueError where the checkpoints `run`'s config names (`study_inputs`), theirs, and so on, lead back
    to `run` or to a run in `below` (the runs that named it)."""
    for source, _ in study_inputs(run).values():
        if source in (*below, run):
            raise ValueError(f"{run}'s config names {source}, which is built on {run}")
        check_chain(source, (*below, run))


for _run in TRAININGS:  # every "{<run>}" names a study run, of each seed the run is trained with, in no loop
    check_chain(_run)
