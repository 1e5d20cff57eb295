"""Bad input by category: experiment YAML structure and encoding, names, output paths, every
agent's hyperparameters, every loader's corrupt files, resumes of another run.

Every case runs the real command line (in this process, so the suite stays quick) and must give
exit status 2, at most 3 lines on stderr (in practice one) naming the problem, no traceback, and
leave every file of the fixture directory (and the device nodes it points at) as it was.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import stat
import zipfile
from pathlib import Path

import numpy as np
import pytest
from uavrl.agents import registry
from uavrl.experiments.cli import main

from uavrl.core.config import preset
from uavrl.world.scenario import make_scenario

EXPERIMENT = """name: e
output: {out}
seeds: [0]
budget: {{episodes: 2, eval_episodes: 1}}
scenarios: [{{name: p, overrides: {{uav.battery_steps: 5}}}}]
agents: [random_walk]
"""
BOMB = "".join(
    f"{c}: &{c} [{', '.join([f'*{p}'] * 9) if p else ', '.join(['lol'] * 9)}]\n"
    for p, c in zip(["", "a", "b", "c", "d", "e"], ["a", "b", "c", "d", "e", "f"])
)
TRAIN = ["train", "--episodes", "2", "--eval-episodes", "1", "-o", "uav.battery_steps=5"]


def _train(out: Path, agent: str) -> None:
    assert main([*TRAIN, "--agent", agent, "--out", str(out)]) == 0


@pytest.fixture(scope="module")
def d(tmp_path_factory) -> Path:
    """A directory of inputs: good and corrupt files, finished runs, a read-only directory."""
    d = tmp_path_factory.mktemp("bad")

    def w(name: str, text: str | bytes) -> Path:
        p = d / name
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(text, bytes):
            p.write_bytes(text)
        else:
            p.write_text(text)
        return p

    good = EXPERIMENT.format(out=d / "exp_out")
    w("exp/good.yaml", good)
    # --- experiment YAML: structure and encoding
    w("exp/dupkey.yaml", good + "seeds: [1]\n")
    w("exp/dupnested.yaml", good.replace("{episodes: 2,", "{episodes: 2, episodes: 3,"))
    w("exp/latin1.yaml", good.encode() + "# caf\xe9\n".encode("latin-1"))
    w("exp/bomb.yaml", good + BOMB.replace("a:", "xa:", 1).replace("*a", "*a"))
    w("exp/bomb2.yaml", BOMB + good)
    w("exp/recursive.yaml", good + "x: &r [*r]\n")
    w("exp/syntax.yaml", good + "agents: [\n")
    w("exp/toplist.yaml", "- 1\n- 2\n")
    w("exp/topscalar.yaml", "hello\n")
    w("exp/pytag.yaml", good + "x: !!python/object/apply:os.system ['touch pwned']\n")
    w("exp/hugeint.yaml", good.replace("seeds: [0]", "seeds: [" + "9" * 5000 + "]"))
    w("exp/deep.yaml", good + "x: " + "[" * 5000 + "]" * 5000 + "\n")
    w("exp/unknown.yaml", good + "budgt: {}\n")
    w("exp/seeds_str.yaml", good.replace("seeds: [0]", "seeds: '0,1'"))
    w("exp/seeds_neg.yaml", good.replace("seeds: [0]", "seeds: [-1]"))
    w("exp/seeds_bool.yaml", good.replace("seeds: [0]", "seeds: [true]"))
    w("exp/seeds_float.yaml", good.replace("seeds: [0]", "seeds: [0.5]"))
    w("exp/seeds_many.yaml", good.replace("seeds: [0]", f"seeds: {list(range(10001))}"))
    w("exp/budget_list.yaml", good.replace("budget: {episodes: 2, eval_episodes: 1}", "budget: [2]"))
    w("exp/budget_key.yaml", good.replace("eval_episodes: 1", "eval_episodez: 1"))
    w("exp/budget_str.yaml", good.replace("episodes: 2,", "episodes: two,"))
    w("exp/budget_neg.yaml", good.replace("eval_episodes: 1", "eval_episodes: -1"))
    w(
        "exp/scen_empty.yaml",
        good.replace("scenarios: [{name: p, overrides: {uav.battery_steps: 5}}]", "scenarios: []"),
    )
    w("exp/scen_noname.yaml", good.replace("{name: p, overrides:", "{overrides:"))
    w("exp/scen_preset.yaml", good.replace("{name: p,", "{name: p, preset: mars,"))
    w("exp/scen_over.yaml", good.replace("overrides: {uav.battery_steps: 5}", "overrides: [1]"))
    w("exp/scen_field.yaml", good.replace("uav.battery_steps: 5", "uav.battery_stepz: 5"))
    w("exp/scen_seed.yaml", good.replace("{name: p,", "{name: p, scenario_seed: -4,"))
    w("exp/agents_empty.yaml", good.replace("agents: [random_walk]", "agents: []"))
    w("exp/agents_int.yaml", good.replace("agents: [random_walk]", "agents: [7]"))
    w("exp/dup_scen.yaml", good.replace("scenarios: [{name: p,", "scenarios: [{name: p}, {name: p,"))
    w("exp/dup_label.yaml", good.replace("agents: [random_walk]", "agents: [random_walk, random_walk]"))
    w("exp/output_int.yaml", good.replace(f"output: {d / 'exp_out'}", "output: 5"))
    # --- names: one safe path component
    for tag, name in [
        ("dot", "'.'"),
        ("dotdot", "'..'"),
        ("slash", "a/b"),
        ("up", "'../up'"),
        ("empty", "''"),
        ("dash", "'-x'"),
        ("hidden", "'.hidden'"),
        ("long", "n" * 101),
        ("space", "'a b'"),
        ("backslash", "'a\\\\b'"),
        ("nul", '"a\\0b"'),
        ("int", "7"),
    ]:
        w(f"exp/scen_name_{tag}.yaml", good.replace("{name: p,", f"{{name: {name},"))
        w(f"exp/label_{tag}.yaml", good.replace("[random_walk]", f"[{{name: random_walk, label: {name}}}]"))
    w("exp/expname_dotdot.yaml", good.replace("name: e", "name: '..'"))
    w("exp/expname_slash.yaml", good.replace("name: e", "name: x/y"))
    # --- output paths
    w("afile", "keep me\n")
    ro = d / "readonly"
    ro.mkdir()
    w("exp/out_file.yaml", good.replace(f"output: {d / 'exp_out'}", f"output: {d / 'afile'}"))
    w("exp/out_under.yaml", good.replace(f"output: {d / 'exp_out'}", f"output: {d / 'afile' / 'x'}"))
    w("exp/out_ro.yaml", good.replace(f"output: {d / 'exp_out'}", f"output: {ro / 'x'}"))
    w("exp/out_dev.yaml", good.replace(f"output: {d / 'exp_out'}", "output: /dev/null"))
    # --- config files
    w("cfg/dup.yaml", "channel:\n  los_a: 1\n  los_a: 2\n")
    w("cfg/latin1.yaml", "channel:\n  los_a: 1 # \xe9\n".encode("latin-1"))
    w("cfg/bomb.yaml", BOMB)
    w("cfg/pytag.yaml", "channel: !!python/object/apply:os.getcwd []\n")
    w("cfg/nonstr.yaml", "1: {los_a: 1}\n")
    w("cfg/section_list.yaml", "channel: [1, 2]\n")
    # --- scenario files
    path = d / "scn/good.npz"
    path.parent.mkdir()
    make_scenario(preset("paper").with_overrides({"users.n_users": 40}), 0).save(path)
    with np.load(path) as z:
        arrays = dict(z)
    data = path.read_bytes()
    w("scn/truncated.npz", data[: len(data) // 2])
    w("scn/empty.npz", b"")
    w("scn/text.npz", "not a zip\n")

    def variant(name: str, **changes) -> None:
        a = dict(arrays)
        a.update(changes)
        np.savez(d / "scn" / name, **a)

    variant("seed_float.npz", seed=np.array(1.5))
    variant("seed_vec.npz", seed=np.arange(3))
    variant("seed_str.npz", seed=np.array("zero"))
    variant("cfg_int.npz", config_json=np.array(5))
    variant("cfg_bad.npz", config_json=np.array("{not json"))
    variant("cfg_list.npz", config_json=np.array("[1, 2]"))
    variant("cfg_field.npz", config_json=np.array(json.dumps({"uav": {"battery_steps": -1}})))
    variant("format.npz", format=np.array("something-else"))
    variant("users_nan.npz", users_xy_m=np.full_like(arrays["users_xy_m"], np.nan))
    variant("objects.npz", users_xy_m=np.array([{"a": 1}] * 3, dtype=object))
    # --- finished runs, and corrupt copies of them
    _train(d / "runs/tab", "tabular")
    _train(d / "runs/dqn", "dqn")

    def copy(src: str, name: str) -> Path:
        dst = d / "runs" / name
        shutil.copytree(d / "runs" / src, dst)
        return dst

    copy("tab", "spec_trunc").joinpath("run_spec.json").write_text('{"experiment": "tr')
    copy("tab", "spec_list").joinpath("run_spec.json").write_text("[1, 2]")
    copy("tab", "spec_nan").joinpath("run_spec.json").write_text('{"seed": NaN}')
    r = copy("tab", "spec_seed")
    spec = json.loads((r / "run_spec.json").read_text())
    (r / "run_spec.json").write_text(json.dumps({**spec, "seed": "zero"}))
    r = copy("tab", "spec_agent")
    (r / "run_spec.json").write_text(json.dumps({**spec, "agent": {**spec["agent"], "name": "evil"}}))
    r = copy("tab", "spec_name")
    (r / "run_spec.json").write_text(json.dumps({**spec, "scenario": {**spec["scenario"], "name": ".."}}))
    copy("tab", "spec_bytes").joinpath("run_spec.json").write_bytes(b"\xff\xfe{}")
    agent = (d / "runs/tab/agent.npz").read_bytes()
    copy("tab", "agent_trunc").joinpath("agent.npz").write_bytes(agent[: len(agent) // 2])
    copy("tab", "agent_empty").joinpath("agent.npz").write_bytes(b"")
    copy("tab", "agent_missing").joinpath("agent.npz").unlink()
    with np.load(d / "runs/tab/agent.npz") as z:
        tables = dict(z)
    r = copy("tab", "agent_nan")
    np.savez(r / "agent.npz", q=np.full_like(tables["q"], np.nan), qbox=tables["qbox"])
    r = copy("tab", "agent_shape")
    np.savez(r / "agent.npz", q=tables["q"][:5], qbox=tables["qbox"])
    r = copy("tab", "agent_objects")
    np.savez(r / "agent.npz", q=np.array([object()] * 2, dtype=object), qbox=tables["qbox"])
    pt = (d / "runs/dqn/agent.pt").read_bytes()
    copy("dqn", "pt_trunc").joinpath("agent.pt").write_bytes(pt[: len(pt) // 2])
    copy("dqn", "pt_empty").joinpath("agent.pt").write_bytes(b"")
    copy("dqn", "pt_missing").joinpath("agent.pt").unlink()
    import torch

    state = torch.load(d / "runs/dqn/agent.pt", weights_only=True)
    r = copy("dqn", "pt_nan")
    bad = {
        k: torch.full_like(v, float("nan")) if v.is_floating_point() else v
        for k, v in state["policy"].items()
    }
    torch.save({**state, "policy": bad}, r / "agent.pt")
    r = copy("dqn", "pt_shape")
    torch.save({**state, "policy": {k: v[:1] for k, v in state["policy"].items()}}, r / "agent.pt")
    r = copy("dqn", "pt_format")
    torch.save({"policy": state["policy"]}, r / "agent.pt")
    r = copy("dqn", "pt_object")
    buf = io.BytesIO()
    torch.save({**state, "extra": Path("x")}, buf)
    (r / "agent.pt").write_bytes(buf.getvalue())
    r = copy("dqn", "pt_zip")
    with zipfile.ZipFile(r / "agent.pt", "w") as z:
        z.writestr("data.pkl", b"garbage")
    # resume inputs: a corrupt commit, a corrupt checkpoint (run marked unfinished)
    for name, change in [
        ("commit_trunc", lambda c: c.write_text('{"episodes": 2')),
        ("commit_type", lambda c: c.write_text(json.dumps({"episodes": "2"}))),
        ("commit_path", lambda c: c.write_text(c.read_text().replace('"000000002"', '"../../x"'))),
    ]:
        r = copy("tab", name)
        change(r / "checkpoint" / "commit.json")
    r = copy("tab", "ckpt_trunc")
    c = json.loads((r / "checkpoint/commit.json").read_text())
    (r / "checkpoint/commit.json").write_text(json.dumps({**c, "finished": False}))
    ck = r / "checkpoint" / c["checkpoint"] / "agent"
    ck.write_bytes(ck.read_bytes()[:100])
    r = copy("tab", "csv_short")
    (r / "checkpoint/commit.json").write_text(json.dumps({**c, "finished": False}))
    (r / "episodes.csv").write_text((r / "episodes.csv").read_text().splitlines()[0] + "\n")
    for name in ("eval", "episodes"):  # a finished run's CSV cut at a row boundary
        r = copy("tab", f"finished_{name}_short")
        lines = (r / f"{name}.csv").read_text().splitlines()
        (r / f"{name}.csv").write_text("\n".join(lines[:-1]) + "\n")
    # summaries of corrupt CSVs
    for name, mangle in [
        ("trunc", lambda t: t[: t.rstrip().rindex(",")]),
        ("text", lambda t: t.replace("\n1,", "\nabc,", 1)),
        ("columns", lambda t: "a,b\n1,2\n"),
        ("bytes", lambda t: t + "\udcff"),
        ("empty", lambda t: ""),
    ]:
        dst = d / f"sum_{name}/s/tabular/seed0"
        shutil.copytree(d / "runs/tab", dst)
        text = (dst / "episodes.csv").read_text()
        (dst / "episodes.csv").write_bytes(mangle(text).encode("utf-8", "surrogateescape"))
    os.chmod(ro, 0o555)
    yield d
    os.chmod(ro, 0o755)


def _case(cat: str, argv: list[str], *words: str):
    return pytest.param(argv, words, id=f"{cat}: {' '.join(argv)[:70]}")


def _exp(name: str, *words: str):
    if name.startswith(("scen_name", "label", "expname")):
        cat = "names"
    elif name.startswith("out_"):
        cat = "paths"
    else:
        cat = "yaml"
    return _case(cat, ["run", f"{{d}}/exp/{name}.yaml", "--no-summary"], *words)


YAML = [
    _exp("dupkey", "duplicate key 'seeds'", "line"),
    _exp("dupnested", "duplicate key 'episodes'"),
    _exp("latin1", "UTF-8"),
    _exp("bomb", "aliases are expanded"),
    _exp("bomb2", "aliases are expanded"),
    _exp("recursive", "recursive aliases"),
    _exp("syntax", "valid YAML", "line"),
    _exp("toplist", "mapping"),
    _exp("topscalar", "mapping"),
    _exp("pytag", "python/object"),
    _exp("hugeint", "4300 digits"),
    _exp("deep", "nested less deeply"),
    _exp("unknown", "budgt", "did you mean 'budget'"),
    _exp("seeds_str", "seeds", "non-empty list"),
    _exp("seeds_neg", "seeds[0]", "-1"),
    _exp("seeds_bool", "seeds[0]", "True"),
    _exp("seeds_float", "seeds[0]", "0.5"),
    _exp("seeds_many", "seeds", "at most 10000"),
    _exp("budget_list", "budget", "mapping"),
    _exp("budget_key", "eval_episodez", "did you mean"),
    _exp("budget_str", "budget.episodes", "'two'"),
    _exp("budget_neg", "budget.eval_episodes", "-1"),
    _exp("scen_empty", "scenarios", "non-empty"),
    _exp("scen_noname", "scenarios[0].name"),
    _exp("scen_preset", "preset", "mars"),
    _exp("scen_over", "scenarios[0].overrides", "mapping"),
    _exp("scen_field", "battery_stepz", "did you mean 'battery_steps'"),
    _exp("scen_seed", "scenario_seed", "-4"),
    _exp("agents_empty", "agents", "non-empty"),
    _exp("agents_int", "agents[0]", "mapping"),
    _exp("dup_scen", "scenarios", "distinct"),
    _exp("dup_label", "agents", "distinct"),
    _exp("output_int", "output", "5"),
    _case("yaml", ["scenario", "--config", "{d}/cfg/dup.yaml"], "duplicate key 'los_a'", "line 3"),
    _case("yaml", ["scenario", "--config", "{d}/cfg/latin1.yaml"], "UTF-8", "offset"),
    _case("yaml", ["scenario", "--config", "{d}/cfg/bomb.yaml"], "aliases"),
    _case("yaml", ["scenario", "--config", "{d}/cfg/pytag.yaml"], "python/object"),
    _case("yaml", ["scenario", "--config", "{d}/cfg/nonstr.yaml"], "config.1", "one of"),
    _case("yaml", ["scenario", "--config", "{d}/cfg/section_list.yaml"], "channel", "section.field"),
    _case("yaml", ["scenario", "--config", "{d}/cfg"], "config file", "not a regular file"),
    _case("yaml", ["scenario", "-o", "tbs.states=&a [*a]"], "--override", "aliases"),
    _case("yaml", ["scenario", "-o", "channel={los_a: 1, los_a: 2}"], "--override", "duplicate"),
    _case("yaml", ["run", "{d}/exp/missing.yaml"], "experiment file", "does not exist"),
]
NAME_TAGS = [
    "dot",
    "dotdot",
    "slash",
    "up",
    "empty",
    "dash",
    "hidden",
    "long",
    "space",
    "backslash",
    "nul",
    "int",
]
NAMES = [
    *[_exp(f"scen_name_{t}", "scenarios[0].name", "one path component") for t in NAME_TAGS],
    *[_exp(f"label_{t}", "agents[0].label", "one path component") for t in NAME_TAGS],
    _exp("expname_dotdot", "name", "one path component"),
    # leaderboard selections: an empty list is refused, never read as "every task"
    *[
        _case("names", ["leaderboard", flag, v, "--out", "{d}/lb", "--docs", "{d}/lb"], flag, "names")
        for flag in ("--tasks", "--agents", "--sensitivity-tasks")
        for v in ("", ",")
    ],
    _case(
        "names",
        ["leaderboard", "--tasks", "paper", "--layouts", "99", "--docs", "{d}/lb"],
        "--layouts = 99",
        "1 to 12",
    ),
    _exp("expname_slash", "name", "one path component"),
]
DEVICES = ["/dev/null"]
PATHS = [
    # train --out: a directory (new or empty), never a file, a device, below a file, read-only
    _case("paths", [*TRAIN, "--agent", "tabular", "--out", "{d}/afile"], "--out", "regular file"),
    _case("paths", [*TRAIN, "--agent", "tabular", "--out", "{d}/afile/x"], "below a file"),
    _case("paths", [*TRAIN, "--agent", "tabular", "--out", "{d}/readonly/x"], "read-only"),
    _case("paths", [*TRAIN, "--agent", "tabular", "--out", "{d}/readonly"], "read-only"),
    _case("paths", [*TRAIN, "--agent", "tabular", "--out", "/dev/null"], "character device"),
    _case("paths", [*TRAIN, "--agent", "tabular", "--out", "{d}/runs/tab"], "--resume", "--overwrite"),
    # evaluate --render PREFIX: refused before the evaluation runs
    _case("paths", ["evaluate", "{d}/runs/tab", "--render", "{d}/readonly/x"], "--render", "read-only"),
    _case("paths", ["evaluate", "{d}/runs/tab", "--render", "{d}/afile/x"], "--render", "below a file"),
    _case("paths", ["evaluate", "{d}/runs/tab", "--render", "/proc/nosuch/x"], "--render", "read-only"),
    _case("paths", ["evaluate", "{d}/runs/tab", "--render", "{d}/scn/.."], "--render", "prefix"),
    # experiment output: and run --output
    _exp("out_file", "output", "regular file"),
    _exp("out_under", "output", "below a file"),
    _exp("out_ro", "output", "read-only"),
    _exp("out_dev", "output", "character device"),
    _case("paths", ["run", "{d}/exp/good.yaml", "--output", "{d}/afile"], "--output", "regular file"),
    _case("paths", ["run", "{d}/exp/good.yaml", "--output", "{d}/afile/x"], "--output", "below a file"),
    _case("paths", ["run", "{d}/exp/good.yaml", "--output", "/dev/null"], "--output", "device"),
    _case("paths", ["run", "{d}/exp/good.yaml", "--output", "{d}/readonly"], "--output", "read-only"),
    # scenario --out (PNG) and --save (.npz): a regular file or a new name
    _case("paths", ["scenario", "--out", "/dev/null"], "--out", "character device"),
    _case("paths", ["scenario", "--out", "{d}/runs"], "--out", "directory"),
    _case("paths", ["scenario", "--out", "{d}/afile/map.png"], "--out", "below a file"),
    _case("paths", ["scenario", "--out", "{d}/readonly/map.png"], "--out", "read-only"),
    _case("paths", ["scenario", "--save", "/dev/null"], "--save", "character device"),
    _case("paths", ["scenario", "--save", "{d}/scn"], "--save", "directory"),
    _case("paths", ["scenario", "--save", "{d}/afile/s.npz"], "--save", "below a file"),
    _case("paths", ["scenario", "--save", "{d}/readonly/s.npz"], "--save", "read-only"),
    _case("paths", ["scenario", "--save", "{d}/scn/.."], "--save", "a file name"),
    # summarize --out, bench --out, reproduce --out / --docs
    _case("paths", ["summarize", "{d}/runs", "--out", "{d}/afile"], "--out", "regular file"),
    _case("paths", ["summarize", "{d}/runs", "--out", "/dev/null"], "--out", "device"),
    _case("paths", ["summarize", "{d}/runs", "--out", "{d}/readonly"], "--out", "read-only"),
    _case("paths", ["bench", "--quick", "--out", "/dev/null"], "--out", "device"),
    _case("paths", ["bench", "--quick", "--out", "{d}/runs"], "--out", "directory"),
    _case("paths", ["bench", "--quick", "--out", "{d}/afile/b.md"], "--out", "below a file"),
    _case("paths", ["reproduce", "--out", "{d}/afile"], "--out", "regular file"),
    _case("paths", ["reproduce", "--out", "/dev/null"], "--out", "device"),
    _case("paths", ["reproduce", "--docs", "{d}/afile/x"], "--docs", "below a file"),
    _case("paths", ["reproduce", "--docs", "{d}/readonly"], "--docs", "read-only"),
]


def _bad_value(check) -> object:
    """A value of the wrong type for a field check."""
    from uavrl.core.config import Choice, ListOf, Number

    if isinstance(check, Number):
        return "not-a-number"
    if isinstance(check, Choice):
        return "no-such-option"
    if isinstance(check, ListOf):
        return "64"
    return "x"


def _every_hyperparameter():
    cases = []
    for name in ("tabular", "dqn", "ppo"):
        factory = registry.get(name)
        for key in factory.defaults:
            value = _bad_value(factory.param_checks[key])
            argv = [*TRAIN, "--agent", name, "-p", f"{key}={value}", "--out", f"{{d}}/new/{name}-{key}"]
            cases.append(_case("hyperparameters", argv, f"agents.{name}.{key}", str(value)))
    return cases


def _p(agent: str, kv: str, *words: str):
    key = kv.split("=")[0]
    argv = [*TRAIN, "--agent", agent, "-p", kv, "--out", f"{{d}}/new/{agent}-{key}-range"]
    return _case("hyperparameters", argv, f"agents.{agent}.{key}", *words)


HYPERPARAMETERS = [
    *_every_hyperparameter(),
    _p("tabular", "learning_rate=0", "> 0"),
    _p("tabular", "gamma=1.5", "<= 1"),
    _p("tabular", "epsilon=.nan", "finite"),
    _p("tabular", "decay=true", "True"),
    _p("tabular", "q_init=1e9", "<= 1e+06"),
    _p("dqn", "gamma=2", "<= 1"),
    _p("dqn", "tau=-3", "> 0"),
    _p("dqn", "tau=0", "> 0"),
    _p("dqn", "buffer_size=0", ">= 1"),
    _p("dqn", "buffer_size=1000000000000", "<= 2e+06"),
    _p("dqn", "batch_size=0", ">= 1"),
    _p("dqn", "train_freq=1.5", "integer"),
    _p("dqn", "gradient_steps=0", ">= 1"),
    _p("dqn", "exploration_fraction=2", "<= 1"),
    _p("dqn", "exploration_final_eps=-1", ">= 0"),
    _p("dqn", "max_grad_norm=0", "> 0"),
    _p("dqn", "net_arch=[0]", "net_arch[0]", ">= 1"),
    _p("dqn", "net_arch=[64, -1]", "net_arch[1]"),
    _p("dqn", "policy=CnnPolicy", "MlpPolicy"),
    _p("dqn", "torch_threads=0", ">= 1"),
    _p("ppo", "clip_range=-1", "> 0"),
    _p("ppo", "n_epochs=0", ">= 1"),
    _p("ppo", "ent_coef=auto", "'auto'"),
    _p("ppo", "vf_coef=.nan", "finite"),
    _p("ppo", "n_steps=1", ">= 2"),
    _p("ppo", "batch_size=1", ">= 2"),
    _p("ppo", "gae_lambda=2", "<= 1"),
    _p("ppo", "learning_rate=-1", "> 0"),
    _p("ppo", "observation=pixels", "position"),
    _p("mec_hover", "speed=3", "agents.mec_hover.speed"),
]
LOADERS = [
    _case("loaders", ["scenario", "--load", "{d}/scn/truncated.npz"], "truncated.npz", "or corrupt"),
    _case("loaders", ["scenario", "--load", "{d}/scn/empty.npz"], "empty.npz", "not an .npz archive"),
    _case("loaders", ["scenario", "--load", "{d}/scn/text.npz"], "text.npz", "not an .npz archive"),
    _case("loaders", ["scenario", "--load", "{d}/scn/missing.npz"], "missing.npz", "missing"),
    _case("loaders", ["scenario", "--load", "{d}/scn/seed_float.npz"], "seed", "float64", "one integer"),
    _case("loaders", ["scenario", "--load", "{d}/scn/seed_vec.npz"], "seed", "(3,)", "one integer"),
    _case("loaders", ["scenario", "--load", "{d}/scn/seed_str.npz"], "seed", "one integer"),
    _case("loaders", ["scenario", "--load", "{d}/scn/cfg_int.npz"], "config_json", "one string"),
    _case("loaders", ["scenario", "--load", "{d}/scn/cfg_bad.npz"], "config_json", "not valid JSON"),
    _case("loaders", ["scenario", "--load", "{d}/scn/cfg_list.npz"], "config_json", "mapping"),
    _case("loaders", ["scenario", "--load", "{d}/scn/cfg_field.npz"], "config_json", "uav.battery_steps"),
    _case("loaders", ["scenario", "--load", "{d}/scn/format.npz"], "format", "something-else"),
    _case("loaders", ["scenario", "--load", "{d}/scn/users_nan.npz"], "users_xy_m", "NaN"),
    _case("loaders", ["scenario", "--load", "{d}/scn/objects.npz"], "objects.npz", "pickled objects"),
    _case("loaders", ["evaluate", "{d}/runs/spec_trunc"], "run_spec.json", "not valid JSON"),
    _case("loaders", ["evaluate", "{d}/runs/spec_list"], "run_spec.json", "holds a list"),
    _case("loaders", ["evaluate", "{d}/runs/spec_nan"], "run_spec.json", "NaN"),
    _case("loaders", ["evaluate", "{d}/runs/spec_seed"], "run spec", "seed is invalid"),
    _case("loaders", ["evaluate", "{d}/runs/spec_agent"], "run spec", "agent"),
    _case("loaders", ["evaluate", "{d}/runs/spec_name"], "run spec", "scenario.name"),
    _case("loaders", ["evaluate", "{d}/runs/spec_bytes"], "run_spec.json", "not UTF-8"),
    _case("loaders", ["evaluate", "{d}/runs/nowhere"], "run directory", "nowhere"),
    _case("loaders", ["evaluate", "{d}/afile"], "run directory", "afile"),
    _case("loaders", ["evaluate", "{d}/runs/agent_trunc"], "agent file", "truncated or corrupt"),
    _case("loaders", ["evaluate", "{d}/runs/agent_empty"], "agent file", "agent.npz"),
    _case("loaders", ["evaluate", "{d}/runs/agent_missing"], "agent file", "missing"),
    _case("loaders", ["evaluate", "{d}/runs/agent_nan"], "agent file", "NaN"),
    _case("loaders", ["evaluate", "{d}/runs/agent_shape"], "agent file", "another deployment"),
    _case("loaders", ["evaluate", "{d}/runs/agent_objects"], "agent file", "pickled objects"),
    _case("loaders", ["evaluate", "{d}/runs/pt_trunc"], "agent file", "truncated or corrupt"),
    _case("loaders", ["evaluate", "{d}/runs/pt_empty"], "agent file", "agent.pt"),
    _case("loaders", ["evaluate", "{d}/runs/pt_missing"], "agent file", "missing"),
    _case("loaders", ["evaluate", "{d}/runs/pt_nan"], "agent file", "NaN"),
    _case("loaders", ["evaluate", "{d}/runs/pt_shape"], "agent file", "wrong shape"),
    _case("loaders", ["evaluate", "{d}/runs/pt_format"], "agent file", "not a uavrl SB3 policy file"),
    _case("loaders", ["evaluate", "{d}/runs/pt_object"], "agent file", "objects other than tensors"),
    _case("loaders", ["evaluate", "{d}/runs/pt_zip"], "agent file", "agent.pt"),
    _case("loaders", ["train", "--resume", "{d}/runs/commit_trunc"], "checkpoint commit", "not valid JSON"),
    _case("loaders", ["train", "--resume", "{d}/runs/commit_type"], "checkpoint commit", "wrong type"),
    _case("loaders", ["train", "--resume", "{d}/runs/commit_path"], "checkpoint commit", "wrong type"),
    _case("loaders", ["train", "--resume", "{d}/runs/ckpt_trunc"], "checkpoint file", "truncated or corrupt"),
    _case(
        "loaders", ["train", "--resume", "{d}/runs/csv_short"], "episodes.csv", "rows where its checkpoint"
    ),
    _case("loaders", ["train", "--resume", "{d}/runs/finished_eval_short"], "eval.csv", "rows where its"),
    _case("loaders", ["train", "--resume", "{d}/runs/finished_episodes_short"], "episodes.csv", "rows where"),
    _case("loaders", ["summarize", "{d}/sum_trunc"], "episodes.csv", "fields"),
    _case("loaders", ["summarize", "{d}/sum_text"], "episodes.csv", "episode on line 2 = 'abc'"),
    _case("loaders", ["summarize", "{d}/sum_columns"], "episodes.csv", "missing columns"),
    _case("loaders", ["summarize", "{d}/sum_bytes"], "episodes.csv", "not UTF-8"),
    _case("loaders", ["summarize", "{d}/sum_empty"], "episodes.csv", "empty"),
]
RESUME = [
    _case("resume", ["train", "--resume", "{d}/runs/tab", "--seed", "1"], "seed = 1", "the run's own 0"),
    _case("resume", ["train", "--resume", "{d}/runs/tab", "--scenario-seed", "3"], "scenario_seed = 3"),
    _case("resume", ["train", "--resume", "{d}/runs/tab", "-p", "gamma=0.5"], "agents.tabular.gamma = 0.5"),
    _case("resume", ["train", "--resume", "{d}/runs/tab", "-o", "users.n_users=100"], "users.n_users = 100"),
    _case("resume", ["train", "--resume", "{d}/runs/tab", "--preset", "urban"], "channel.eta_los_db"),
    _case("resume", ["train", "--resume", "{d}/runs/tab", "--agent", "dqn"], "agent = 'dqn'"),
    _case("resume", ["train", "--resume", "{d}/runs/tab", "--episodes", "5"], "episodes = 5", "--extend"),
    _case("resume", ["train", "--resume", "{d}/runs/tab", "--eval-every", "1"], "budget.eval_every = 1"),
    _case("resume", ["train", "--resume", "{d}/runs/tab", "--extend", "1"], "--extend = 1", "more than"),
    _case("resume", ["train", "--resume", "{d}/runs/tab", "--out", "{d}/runs/dqn"], "--out"),
    _case("resume", ["train", "--resume", "{d}/runs/nowhere"], "--resume", "nowhere"),
    _case("resume", ["train", "--agent", "tabular", "--out", "{d}/new/x", "--extend", "4"], "--extend = 4"),
    _case("resume", ["train", "--episodes", "2"], "--agent"),
    _case("resume", ["run", "--resume", "{d}/afile"], "--resume", "output directory"),
    _case("resume", ["run", "{d}/exp/good.yaml", "--extend", "3"], "--extend = 3", "--resume"),
]
ALL = YAML + NAMES + PATHS + HYPERPARAMETERS + LOADERS + RESUME


def snapshot(root: Path) -> dict[str, object]:
    out: dict[str, object] = {}
    for p in sorted(root.rglob("*")):
        st = p.lstat()
        key = str(p.relative_to(root))
        # an atomic rewrite is a new inode and a new mtime, an edit in place a new mtime
        out[key] = (st.st_mode, st.st_size, st.st_ino, st.st_mtime_ns)
    for dev in DEVICES:
        out[dev] = os.stat(dev).st_mode  # still a character device, never replaced
    return out


@pytest.mark.parametrize("argv, words", ALL)
def test_bad_input_is_one_line_exit_2_and_changes_nothing(d, capsys, argv, words):
    argv = [a.replace("{d}", str(d)) for a in argv]
    before = snapshot(d)
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert 1 <= len(lines) <= 3, err
    assert "Traceback" not in err
    assert len(lines[0]) < 700, lines[0]  # a value is never printed whole
    for w in words:
        assert w in err, (w, err)
    assert snapshot(d) == before
    assert stat.S_ISCHR(os.stat("/dev/null").st_mode)


def test_the_categories_have_their_floors():
    counts = {
        "yaml": len([c for c in ALL if c.id.startswith("yaml")]),
        "names": len([c for c in ALL if c.id.startswith("names")]),
        "paths": len([c for c in ALL if c.id.startswith("paths")]),
        "hyperparameters": len([c for c in ALL if c.id.startswith("hyperparameters")]),
        "loaders": len([c for c in ALL if c.id.startswith("loaders")]),
        "resume": len([c for c in ALL if c.id.startswith("resume")]),
    }
    assert sum(counts.values()) == len(ALL) >= 120, counts
    assert min(counts.values()) >= 10, counts


def test_every_hyperparameter_of_every_builtin_agent_has_a_check():
    for name in ("tabular", "dqn", "ppo"):
        factory = registry.get(name)
        assert set(factory.defaults) <= set(factory.param_checks), name


@pytest.mark.parametrize(
    "text",
    [
        '{"k": "x"}',
        '{"k": {}}',
        '{"k": {"planner": "abc"}}',
        '{"k": {"planner": 0.5, "positions": [[1, 2]]}}',
    ],
)
def test_a_damaged_plan_cache_entry_is_recomputed(tmp_path, text):
    from uavrl.experiments.board import references

    (tmp_path / "references.json").write_text(text)
    assert references.read_references(tmp_path / "references.json") == {}
    (tmp_path / "leaderboard").mkdir()
    (tmp_path / "leaderboard" / "references.json").write_text('{"k": ')
    assert references.load_references(tmp_path) == {}


def test_a_plan_cache_that_cannot_be_written_keeps_the_summary(d, tmp_path, monkeypatch):
    from uavrl.experiments import outcome
    from uavrl.experiments.board import references

    (tmp_path / "references.json").mkdir()  # the cache file's name is taken by a directory
    monkeypatch.setenv(references.CACHE_DIR_ENV, str(tmp_path))
    monkeypatch.setattr(references, "plan_entry", lambda sim: {"planner": 0.9, "bound": 1.0, "seconds": 0.0})
    ref = outcome.planner_reference(outcome.load_run(d / "runs/tab", load_agent=False))
    assert ref.planner == 0.9 and "not cached" in ref.source
