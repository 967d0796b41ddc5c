"""Reference solution of exercise 11: navbook's NEES (graded with allow_navbook), and the
notebook's experiment run with navbook (the mystery robot of
navbook.grading.ex11_tuning.write_mystery_experiment, rebuilt here with navbook.sim)."""

import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from navbook import io, sim
from navbook.consistency import nees
from navbook.robots import get_robot_class


def scale_k(x_pred, C_pred, x_true, k0):
    return float(k0 * np.mean(nees(x_pred, C_pred, x_true)) / 3.0)


def tuned_k():
    cfg = sim.SimConfig(kl=6.4e-5, kr=6.4e-5)
    run = sim.simulate(sim.shipped_world("corridor"), steps=300, seed=16, config=cfg)
    run = replace(run, config=replace(cfg, kl=1e-5, kr=1e-5))
    with tempfile.TemporaryDirectory() as tmp:
        setup = sim.write_experiment(run, Path(tmp) / "mystery")
        exp = io.read_setup(setup)
        truth = sim.read_truth(setup.parent / "truth.csv")
        robot = get_robot_class(exp.robot.cls).from_settings(exp.robot)
        xp, Cp, xt = [], [], []
        for t, step in enumerate(io.iter_steps(exp)):
            if t == 0:
                continue
            start = robot.copy(x=truth[t - 1, 2:5], C=np.zeros((3, 3)))
            pred, _, _ = start.predict_step(step.array(1), exp.sensors[1])
            xp.append(pred.x)
            Cp.append(pred.C)
            xt.append(truth[t, 2:5])
        return scale_k(np.array(xp), np.array(Cp), np.array(xt), exp.sensors[1].kl)
