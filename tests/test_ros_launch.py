"""The ROS 2 launch files and parameter files of limen_ros (launch/, config/).

Jazzy's `launch` and `launch_ros` have no PyPI wheels (rclpy and the message packages
do), so `ros2 launch` cannot run here. Instead: colcon installs the files into
share/limen_ros/; each launch file is parsed, never executed, and may name only the
package's installed executables, its installed parameter files, arguments it declares
and parameters its nodes declare; each YAML file is given to its node (`--params-file`)
and the running node, asked over its parameter services, reports those values."""

import ast
import importlib
import json
import os
import re
import subprocess
import time

import pytest
import yaml

rclpy = pytest.importorskip("rclpy",
                            reason="ROS 2 Jazzy wheels not installed (pip install '.[ros]')")

from ros_nodes import ROOT, Nodes, executable  # noqa: E402

SRC = ROOT / "ros_ws" / "src" / "limen_ros"
SAMPLE = ROOT / "bags" / "gridworld-easy-c0000"
DOMAIN = 200 + os.getpid() % 25  # one per node below: a sim must not see an evolve to serve
LAUNCH_FILES = {"evolve.launch.py": {"evolve", "sim"}, "deploy.launch.py": {"phi"},
                "replay.launch.py": {"replay", "phi"}}
CONFIG_FILES = {"evolve.yaml": "evolve", "sim.yaml": "sim", "phi.yaml": "phi",
                "replay.yaml": "replay"}
ROBOT_FILES = {"go1.yaml": "phi", "panda.yaml": "phi"}  # phi on a robot's own topics
NODE_NAME = {"evolve": "limen_evolve", "sim": "limen_sim", "phi": "limen_phi",
             "replay": "limen_replay"}
# The names a launch file may import and the keywords it may pass, as in launch 3.4.3 and
# launch_ros 0.26.6 (Jazzy's releases); extend only after checking there.
LAUNCH_API = {
    "launch": {"LaunchDescription"},
    "launch.actions": {"DeclareLaunchArgument", "OpaqueFunction", "Shutdown", "GroupAction",
                       "IncludeLaunchDescription", "LogInfo", "RegisterEventHandler",
                       "TimerAction"},
    "launch.substitutions": {"LaunchConfiguration", "PathJoinSubstitution", "TextSubstitution"},
    "launch_ros.actions": {"Node"},
    "launch_ros.parameter_descriptions": {"ParameterValue"},
}
KEYWORDS = {
    "Node": {"package", "executable", "name", "namespace", "exec_name", "parameters",
             "remappings", "ros_arguments", "arguments", "output", "on_exit", "respawn",
             "respawn_delay", "emulate_tty", "additional_env", "cwd"},
    "DeclareLaunchArgument": {"default_value", "description", "choices"},
    "OpaqueFunction": {"function", "args", "kwargs"},
    "Shutdown": {"reason"},
}


@pytest.fixture(scope="module")
def ws(ros_ws):
    return ros_ws


def _start(nodes: Nodes, label: str, exe: str, params_file, **params):
    """Start an executable with a parameter file, then ``-p`` overrides (which win)."""
    args = [executable(nodes.env, exe), "--ros-args", "--params-file", str(params_file)]
    for k, v in params.items():
        args += ["-p", f"{k}:={v}"]
    log = open(nodes.logdir / f"{label}.log", "w")
    nodes.procs[label] = subprocess.Popen(args, env=nodes.env, stdout=log,
                                          stderr=subprocess.STDOUT, start_new_session=True)
    return nodes.procs[label]


def _reported(domain: int, node_name: str, timeout: float) -> dict:
    """Every parameter the node declares, with its value, over its parameter services (they
    answer only once the node's constructor is done: the node spins after it)."""
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain)
    node = rclpy.create_node("limen_test_params", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)

    def ask(send, seconds=60):
        # Fast DDS can match a service's request topic before its reply topic: the node
        # then drops its answer ("failed to send response"), so ask again until answered.
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            future = send()
            ex.spin_until_future_complete(future, timeout_sec=5)
            if future.done():
                return future.result()
        raise AssertionError(f"{node_name}: no answer from its parameter services in {seconds} s")

    try:
        client = AsyncParameterClient(node, node_name)
        assert client.wait_for_services(timeout_sec=timeout), f"{node_name}: no parameter services"
        names = list(ask(client.list_parameters).result.names)
        values = ask(lambda: client.get_parameters(names)).values
        return {n: parameter_value_to_python(v) for n, v in zip(names, values)}
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)


@pytest.fixture(scope="module")
def started(ws, tmp_path_factory):
    """Each node started from its installed YAML file, each on its own ROS domain, with
    what it needs here to start and stay up; the evolve node also with ppo:=paper."""
    base = tmp_path_factory.mktemp("params")
    extra = {"evolve": {"out": base / "run", "ppo": "paper"},
             "sim": {},
             "phi": {"interface": SAMPLE / "policy" / "interface.py"},
             "replay": {"bag": SAMPLE / "bag", "start_delay_s": 600.0}}  # plays nothing
    runs = {}
    try:
        for i, (yaml_name, exe) in enumerate(CONFIG_FILES.items()):
            nodes = Nodes(ws["env"], DOMAIN + i, base)
            proc = _start(nodes, exe, exe, ws["share"] / "config" / yaml_name, **extra[exe])
            runs[exe] = {"nodes": nodes, "proc": proc, "domain": DOMAIN + i,
                         "overridden": set(extra[exe])}
        for exe, r in runs.items():
            r["params"] = _reported(r["domain"], NODE_NAME[exe], 180)
            assert r["proc"].poll() is None, r["nodes"].log(exe)[-3000:]
        yield {"runs": runs, "dir": base}
    finally:
        for r in runs.values():
            r["nodes"].close()


def test_launch_and_parameter_files_are_installed_where_the_ament_index_finds_them(ws, monkeypatch):
    from ament_index_python.packages import get_package_share_directory

    monkeypatch.setenv("AMENT_PREFIX_PATH", ws["env"]["AMENT_PREFIX_PATH"])
    share = get_package_share_directory("limen_ros")  # as the launch files find their config
    assert os.path.samefile(share, ws["share"])
    for folder, names in (("launch", LAUNCH_FILES), ("config", {**CONFIG_FILES, **ROBOT_FILES})):
        installed = {p.name: p.read_bytes() for p in (ws["share"] / folder).iterdir()}
        source = {p.name: p.read_bytes() for p in (SRC / folder).iterdir()}
        assert set(installed) == set(names) and installed == source, folder


def _calls(tree, name):
    for n in ast.walk(tree):
        if isinstance(n, ast.Call):
            f = n.func
            if (f.id if isinstance(f, ast.Name) else getattr(f, "attr", None)) == name:
                yield n


def _const(node):
    return node.value if isinstance(node, ast.Constant) and isinstance(node.value, str) else None


def _check_launch_file(path, executables, declared_params, config_dir):
    src = path.read_text()
    compile(src, str(path), "exec")
    tree = ast.parse(src)
    assert "generate_launch_description" in {f.name for f in tree.body
                                             if isinstance(f, ast.FunctionDef)}
    for imp in ast.walk(tree):
        if isinstance(imp, ast.Import):
            assert {a.name for a in imp.names} <= {"os"}, ast.dump(imp)
        elif isinstance(imp, ast.ImportFrom):
            names = {a.name for a in imp.names}
            if imp.module == "ament_index_python.packages":  # installed: check the real one
                mod = importlib.import_module(imp.module)
                assert all(hasattr(mod, n) for n in names), names
            else:
                assert imp.module in LAUNCH_API and names <= LAUNCH_API[imp.module], ast.dump(imp)
    for call_name, allowed in KEYWORDS.items():
        for call in _calls(tree, call_name):
            assert {k.arg for k in call.keywords} <= allowed, (call_name, ast.dump(call))
    nodes = list(_calls(tree, "Node"))
    named = set()
    for call in nodes:
        kw = {k.arg: _const(k.value) for k in call.keywords}
        assert kw["package"] == "limen_ros" and kw["executable"] in executables, kw
        named.add(kw["executable"])
    assert named == LAUNCH_FILES[path.name]
    for call in _calls(tree, "get_package_share_directory"):
        assert [_const(a) for a in call.args] == ["limen_ros"]
    # Arguments: each one used is declared; each one declared is a parameter of one of
    # this file's nodes, or says how many sims to start or which parameter file to read.
    args = {_const(c.args[0]) for c in _calls(tree, "DeclareLaunchArgument")}
    used = {_const(c.args[0]) for name in ("LaunchConfiguration", "arg")
            for c in _calls(tree, name) if c.args and _const(c.args[0])}
    assert used <= args, used - args
    assert named <= set(declared_params), f"start {named - set(declared_params)} in `started`"
    params = set().union(*(declared_params[e] for e in named))
    meta = {a for a in args if a == "sims" or a.endswith("_params")}
    assert args - meta <= params, (args - meta) - params
    keys = {_const(k) for d in ast.walk(tree) if isinstance(d, ast.Dict) for k in d.keys}
    overrides = {_const(e) for a in tree.body if isinstance(a, ast.Assign)
                 and getattr(a.targets[0], "id", None) == "OVERRIDES" for e in ast.walk(a.value)}
    assert (keys | overrides) - {None} <= params, ((keys | overrides) - {None}) - params
    assert (overrides - {None}) <= args
    yamls = {s for s in map(_const, ast.walk(tree)) if s and re.fullmatch(r"\w+\.yaml", s)}
    assert yamls and all((config_dir / y).is_file() for y in yamls), yamls
    assert {CONFIG_FILES[y] for y in yamls} == named  # each node gets its own file
    for m in meta - {"sims"}:
        assert m.removesuffix("_params") in named


def test_each_launch_file_parses_and_names_only_what_the_package_installs(ws, started):
    declared = {exe: set(r["params"]) for exe, r in started["runs"].items()}
    installed = {p.name for p in (ws["share"].parent.parent / "lib" / "limen_ros").iterdir()}
    for exe in {e for names in LAUNCH_FILES.values() for e in names}:
        executable(ws["env"], exe)  # installed, found through the ament index as ros2 run does
    for name in LAUNCH_FILES:
        _check_launch_file(ws["share"] / "launch" / name, installed, declared,
                           ws["share"] / "config")


def test_each_parameter_file_holds_only_what_its_node_declares_and_the_node_takes_it(ws, started):
    for yaml_name, exe in CONFIG_FILES.items():
        run = started["runs"][exe]
        doc = yaml.safe_load((ws["share"] / "config" / yaml_name).read_text())
        (key, body), = doc.items()
        assert key in ("/**", NODE_NAME[exe]) and set(body) == {"ros__parameters"}, key
        given = body["ros__parameters"]
        assert given and set(given) <= set(run["params"]), set(given) - set(run["params"])
        for k, v in given.items():
            if k not in run["overridden"]:
                got = run["params"][k]
                assert got == v and type(got) is type(v), (yaml_name, k, got, v)
        assert run["proc"].poll() is None, run["nodes"].log(exe)[-3000:]


def test_evolve_node_with_ppo_paper_records_the_paper_preset_in_run_json(started):
    from limen.training.config import preset_overrides
    from limen.core.task import load_task

    settings = json.loads((started["dir"] / "run" / "run.json").read_text())
    ppo, budget = preset_overrides(load_task("gridworld-easy"), "paper")
    assert settings["task"] == "gridworld-easy" and settings["ppo"] == ppo
    assert ppo["preset"] == "paper" and settings["budget"] == budget and budget
    assert started["runs"]["evolve"]["params"]["ppo"] == "paper"


def test_evolve_node_refuses_a_preset_the_task_lacks_and_writes_nothing(ws, tmp_path):
    nodes = Nodes(ws["env"], DOMAIN + len(CONFIG_FILES), tmp_path)
    try:
        proc = _start(nodes, "evolve", "evolve", ws["share"] / "config" / "evolve.yaml",
                      out=tmp_path / "run", ppo="fastest")
        assert proc.wait(180) != 0
    finally:
        nodes.close()
    log = nodes.log("evolve")
    assert "ppo:=fastest" in log and "no trainer preset 'fastest'" in log and "paper" in log
    assert not (tmp_path / "run" / "run.json").exists()


@pytest.mark.parametrize("yaml_name,task", [("go1.yaml", "go1-push"), ("panda.yaml", "panda-track")])

def test_a_robots_parameter_file_starts_phi_on_that_robots_topics(ws, tmp_path, yaml_name, task):
    """config/go1.yaml and config/panda.yaml (robot mode, docs/robot.md): phi
    declares every parameter the file sets, takes its values and stays up."""
    pytest.importorskip("mujoco")
    from limen.safety.program import Interface, exported
    from limen.core.task import load_task

    t = load_task(task, "robot")
    iface = tmp_path / "robot_default.py"
    iface.write_text(exported(Interface(t.default_observation, t.default_reward), "robot",
                              t.constants))
    doc = yaml.safe_load((ws["share"] / "config" / yaml_name).read_text())
    given = doc["limen_phi"]["ros__parameters"]
    assert given["task"] == task and given["observe"] == "robot"
    assert {f"{m}_topic" for m in t.sensor_messages} <= set(given)
    domain = DOMAIN + 4 + list(ROBOT_FILES).index(yaml_name)  # past `started`'s, <= 230
    nodes = Nodes(ws["env"], domain, tmp_path)
    try:
        proc = _start(nodes, "phi", "phi", ws["share"] / "config" / yaml_name,
                      interface=str(iface))
        got = _reported(domain, NODE_NAME["phi"], 180)
        assert proc.poll() is None, nodes.log("phi")[-3000:]
    finally:
        nodes.close()
    for k, v in given.items():
        assert got[k] == v, (k, got[k], v)
