"""TensorBoard's validation curve at the true transition count: one scalar per scenario, the final evaluation
included, read back with TensorBoard's own EventAccumulator."""

import pandas as pd
import pytest

from fipwc_cli.train.run import train
from fipwc_cli.validate import compose

TINY = ["agent.total_timesteps=480", "agent.learning_starts=100", "agent.actor_layers=[8]",
        "agent.critic_layers=[8]", "agent.batch_size=32", "train.eval_freq=160", "train.eval_runs=4",
        "train.checkpoint_freq=160", "sim.duration=1.0", "train.progress=false", "train.tensorboard=true",
        "train.n_envs=4"]


def test_eval_scalars_sit_at_their_transition_counts(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    d = train(compose([*TINY, f"train.out_dir={tmp_path}"]))
    ev = pd.read_csv(d / "evaluations.csv")
    assert ev["timesteps"].tolist() == [160, 320, 480]  # the last one is the final model's
    acc = EventAccumulator(str(d), size_guidance={"scalars": 0})
    acc.Reload()
    tags = acc.Tags()["scalars"]
    for tag, col in [("eval/mean_reward", "mean"), ("eval/median_reward", "median"),
                     ("eval/mean_reward/paper", "mean_paper"), ("eval/mean_reward/no_zdot", "mean_no_zdot")]:
        assert tag in tags, tags
        got = acc.Scalars(tag)
        assert [e.step for e in got] == [160, 320, 480], tag  # each once, at its own step
        assert [e.value for e in got] == pytest.approx(ev[col].tolist(), rel=1e-6, abs=1e-5), tag
    assert [e.step for e in acc.Scalars("eval/diverged")] == [160, 320, 480]
