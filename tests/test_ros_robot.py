"""Robot mode over ROS (issue 36): the `sim` node in external control publishes what a robot's
drivers publish (the task's sensors as its sensor model reads them, as sensor_msgs/
JointState, Imu, nav_msgs/Odometry, geometry_msgs/PointStamped, Vector3Stamped) and the
`phi` node, subscribed to exactly those, runs φ and the policy and sends the action back.
For go1-push and panda-track the episode equals the offline `limen.jobs.rollout` of the
same policy, interface and seed (the same sensor draws); the bag holds the robot's
standard messages and the privileged state apart, the official MCAP reader decodes it, and
`limen score` re-scores it. A φ evolved in sim mode is refused by `phi` on those topics."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="ROS 2 Jazzy wheels not installed (pip install '.[ros]')")
pytest.importorskip("rosbags", reason="rosbags not installed (pip install '.[ros]')")
pytest.importorskip("mcap_ros2", reason="mcap-ros2-support not installed (pip install '.[ros]')")
pytest.importorskip("mujoco")

from ros_nodes import Nodes  # noqa: E402
from test_bags_mcap import official  # noqa: E402

DOMAIN = 96 + os.getpid() % 15  # + up to 9: 96-119, which no other test file takes
STEPS = 30


def _bundle(task, path):
    """A random policy (actions far from 0) on the task's robot default φ, exported."""
    import jax

    from limen.training.policy import save_policy
    from limen.safety.program import Interface, exported
    from limen.training.mlp import init_policy

    iface = Interface(task.default_observation, task.default_reward)
    dim = _obs_dim(task)
    params = init_policy(jax.random.key(7), dim, task.action_dim, (32,))
    params["actor"][-1]["w"] = params["actor"][-1]["w"] * 20.0
    text = exported(iface, f"robot default of {task.name}", task.constants)
    save_policy(path, params, obs_dim=dim, action_dim=task.action_dim,
                config={"activation": "tanh", "discrete": False}, interface_source=text)
    return iface, path / "interface.py"


def _obs_dim(task):
    import jax
    import jax.numpy as jnp

    from limen.core.mode import Sensed
    from limen.robot.phi import _observation_fn

    zeros = Sensed({n: jnp.zeros(s.shape, jnp.float32) for n, s in task.sensors.items()})
    return int(jax.eval_shape(_observation_fn(task.default_observation, task), zeros).shape[0])


@pytest.mark.parametrize("name,seed", [("go1-push", 2), ("panda-track", 5)])
def test_sim_and_phi_on_standard_messages_close_the_loop_as_the_offline_rollout(
        ros_env, tmp_path, name, seed):
    from limen.rosio.bags import read_bag
    from limen.training.policy import load_policy
    from limen.rosio.robot_bags import robot_topic
    from limen.jobs.rollout import rollout
    from limen.core.task import load_task

    task = load_task(name, "robot")
    iface, iface_path = _bundle(task, tmp_path / "policy")
    policy = load_policy(tmp_path / "policy")
    offline = rollout(task, iface, policy, steps=STEPS, seed=seed)

    nodes = Nodes(ros_env, DOMAIN + len(name) % 5, tmp_path)
    try:
        phi = nodes.start("phi", "phi", task=name, observe="robot", interface=str(iface_path),
                          policy=str(tmp_path / "policy"), seed=seed)
        sim = nodes.start("sim", "sim", control="external", observe="robot", task=name,
                          seed=seed, steps=STEPS, out=str(tmp_path), interface=str(iface_path))
        sim.wait(240)
        assert sim.returncode == 0, nodes.log("sim")[-3000:]
        assert phi.poll() is None, nodes.log("phi")[-3000:]
    finally:
        nodes.close()
    episode = json.loads((tmp_path / f"episode-{seed}.json").read_text())
    assert episode["steps"] == STEPS and episode["obs_received"] == STEPS, episode
    np.testing.assert_allclose(np.asarray(episode["action"]), offline.action, atol=1e-5)
    live = read_bag(episode["bag"])
    np.testing.assert_allclose(live.obs, offline.obs, atol=1e-5)
    for n, v in offline.sensed.items():
        np.testing.assert_allclose(live.sensed[n], v, atol=1e-5, err_msg=n)

    # the bag: the robot's standard messages, the simulator's privileged state apart
    got, _ = official(Path(episode["bag"]))
    for message, (ros_type, _) in task.sensor_messages.items():
        schema, rows = got[robot_topic(name, message)]
        assert schema == ros_type.replace("/", "/msg/") and len(rows) == STEPS + 1
    privileged = [t for t in got if "/privileged/" in t]
    layout = [t for t in got if "/raw/" in t or t == f"/limen/{name.replace('-', '_')}/joint_states"]
    assert privileged and not layout, layout  # no sim-mode layout topics in a robot bag
    if name == "go1-push":  # a decoded IMU message as any ROS tool sees it
        imu = got[robot_topic(name, "imu")][1][0][1]
        assert abs(imu.linear_acceleration.z - 9.81) < 0.5 and imu.orientation_covariance[0] == -1
    out = subprocess.run([sys.executable, "-m", "limen.cli", "score", episode["bag"],
                          "--interface", str(iface_path), "--json"],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    score = json.loads(out.stdout)
    assert score["observe"] == "robot" and score["obs_max_abs_diff"] < 1e-5, score


def test_phi_refuses_a_sim_mode_interface_on_the_robots_topics(ros_env, tmp_path):
    from limen.safety.program import Interface, exported
    from limen.core.task import load_task

    task = load_task("go1-push")
    path = tmp_path / "sim_default.py"
    path.write_text(exported(Interface(task.default_observation, task.default_reward), "sim",
                             task.constants))
    nodes = Nodes(ros_env, DOMAIN + 9, tmp_path)
    try:
        phi = nodes.start("phi", "phi", task="go1-push", observe="robot", interface=str(path))
        phi.wait(120)
    finally:
        nodes.close()
    log = nodes.log("phi")
    assert phi.returncode != 0, log[-2000:]
    assert 'state.info["push_force"]' in log and "evolved in sim mode" in log, log[-2000:]
