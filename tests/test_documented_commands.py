"""Every command the documentation shows works: README.md and docs/*.md (and the pipeline's own
stage commands, dvc.yaml with params.yaml's values).

Collected: each ``python …``, ``dvc …`` and ``make …`` command in a shell code block or in inline
code, and each inline run of Hydra overrides (``logger=wandb logger.wandb.offline=false``).
Each is checked without doing its work:

* a Hydra program (``train.py``, ``evaluate.py``, ``diagnose.py``, ``python -m vs_lightning.…``)
  composes its config with ``--cfg job`` (the project's config-group check runs too); a sweep
  (``-m key=a,b``) is composed value by value;
* another script (``benchmarks/…``) answers ``--help``, and takes every ``--flag`` shown;
* ``make TARGET``: ``make -n TARGET`` succeeds (the target exists);
* ``dvc SUB…``: ``dvc SUB… --help`` succeeds and lists every flag shown; ``-S key=value`` names a
  key of params.yaml (``train.extra`` / ``evaluate.extra``: their overrides compose); ``dvc repro
  STAGE`` names a stage of dvc.yaml;
* inline overrides compose with one of the programs (with an option of the key's config group
  selected where the key lives in one: ``controller.ransac_px=2`` needs ``controller=pnp``), or
  name keys of params.yaml (``render.trajectory=mixed``).

The Hydra compositions run in a few worker processes side by side, each composing many commands
in-process (one interpreter start-up per worker, not per command); inline override runs that
cannot collide are composed together (one at a time again if that fails).
"""
from __future__ import annotations

import json
import os
import re
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
CONF = REPO / "conf"
HYDRA_SCRIPTS = {"train.py", "evaluate.py", "diagnose.py"}
#: python -m modules that are Hydra apps (cli.structured_app); --cfg job composes them
HYDRA_MODULES = {"vs_lightning.data.render", "vs_lightning.data.check", "vs_lightning.export",
                 "vs_lightning.benchmark_weights", "vs_lightning.models.release", "vs_lightning.report", "vs_lightning.viz.benchmark",
                 "vs_lightning.servo.live", "vs_lightning.servo.onpolicy"}
#: python -m modules with an argparse CLI; --help must name the flags a command uses
ARGPARSE_MODULES = {"vs_lightning.side_by_side"}
DVC_GROUPS = {"exp", "metrics", "plots", "params", "stage", "remote", "cache", "queue", "data"}
SHELL_WORDS = {"do", "then", "else", "elif", "if", "while", "until", "time", "exec", "!"}
ENV_ASSIGNMENT = re.compile(r"^[A-Z_][A-Z0-9_]*=")
OVERRIDE = re.compile(r"^[+~]?[a-z_][\w.@/-]*=\S*$")
WORKERS = max(2, min(4, os.cpu_count() or 2))  # composing workers (and other checks) side by side

#: what is shown on purpose without composing, each with its reason
ALLOWED: dict[str, str] = {
    "key=value": "architecture.md: the override syntax itself",
    "model=flownet_huge": "training.md: an example of an option that is refused",
    "scene=vssd/castle": "training.md: an example of an option that is refused",
    "python evaluate.py controller=half_oracle": "extending.md: the recipe's example controller "
                                                 "(tests/test_extending.py adds one and runs it)",
    "scene=vssd/NAME": "extending.md: the recipe's placeholder for a new scene",
    "python evaluate.py scene=vssd/NAME": "extending.md: the recipe's placeholder for a new scene",
}


@dataclass
class Shown:
    """A command or a run of overrides shown in the docs."""

    where: str  # file:line
    words: list[str]  # shell words, quotes removed
    inline_overrides: bool = False
    problems: list[str] = field(default_factory=list)

    @property
    def text(self) -> str:
        return " ".join(self.words)


# ------------------------------------------------------------------------------------------ collecting
def _shell_words(line: str) -> list[list[str]]:
    """The simple commands of a shell line (split at ; && || | ( )), each a list of words."""
    lex = shlex.shlex(line, posix=True, punctuation_chars=";&|()")
    lex.whitespace_split = True
    lex.commenters = "#"
    try:
        tokens = list(lex)
    except ValueError:  # an unbalanced quote: not a shell line
        return []
    commands, cur = [], []
    for tok in tokens:
        if tok and set(tok) <= set(";&|()"):
            commands.append(cur)
            cur = []
        else:
            cur.append(tok)
    commands.append(cur)
    out = []
    for words in commands:
        while words and (words[0] in SHELL_WORDS or ENV_ASSIGNMENT.match(words[0])):
            words = words[1:]
        if words:
            out.append(words)
    return out


def _spans(path: Path):
    """(line, text, in_code_block) of every shell code-block line (continuations joined) and
    every inline code span outside code blocks."""
    lines = path.read_text().splitlines()
    fence, lang, pending, start = None, "", "", 0
    for i, line in enumerate(lines, 1):
        m = re.match(r"^\s*(```+|~~~+)\s*([\w+-]*)", line)
        if m and (fence is None or m.group(1) == fence):
            if fence is None:
                fence, lang = m.group(1), m.group(2).lower()
            else:
                fence = None
            continue
        if fence is not None:
            if lang not in ("", "bash", "sh", "shell", "console"):
                continue
            if not pending:
                start = i
            if line.rstrip().endswith("\\"):
                pending += line.rstrip()[:-1] + " "
                continue
            yield start, pending + line, True
            pending = ""
        else:
            for span in re.findall(r"`([^`]+)`", line):
                yield i, span, False


def _pipeline_commands() -> list[tuple[str, str]]:
    """(where, command) of every stage command of dvc.yaml, ``${…}`` filled in from params.yaml."""
    from vs_lightning.benchmark_weights import stage_commands

    out = []
    for name, commands in stage_commands(REPO).items():
        for cmd in commands:
            out.append((f"dvc.yaml:{name}", cmd))
            if "vs_lightning.side_by_side" in cmd:  # and each command it runs, as its own
                out += [(f"dvc.yaml:{name}", w) for w in shlex.split(cmd) if w.startswith("python ")]
    return out


def collect() -> list[Shown]:
    shown, seen = [], set()
    if (REPO / "dvc.yaml").is_file():  # the pipeline's own commands, as DVC runs them
        for where, cmd in _pipeline_commands():
            for words in _shell_words(cmd):
                if words[0] == "python" and (words[0], tuple(words)) not in seen:
                    seen.add((words[0], tuple(words)))
                    shown.append(Shown(where, words))
    for path in DOCS:
        rel = path.relative_to(REPO)
        for line, text, in_block in _spans(path):
            for words in _shell_words(text.replace("\\|", "|")):
                key = (words[0], tuple(words))
                if words[0] in ("python", "python3", "dvc", "make") and len(words) > 1:
                    item = Shown(f"{rel}:{line}", words)
                elif not in_block and all(OVERRIDE.match(w) for w in words):
                    item = Shown(f"{rel}:{line}", words, inline_overrides=True)
                else:
                    continue
                if key not in seen:
                    seen.add(key)
                    shown.append(item)
    return shown


# ------------------------------------------------------------------------------------------ checking
#: composes each item's alternatives in-process, in order, until one succeeds (JSON in and out)
RUNNER = r"""
import contextlib, io, json, os, runpy, sys
from hydra.core.global_hydra import GlobalHydra

def run(argv):
    out, err, rc = io.StringIO(), io.StringIO(), 0
    saved = sys.argv
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            if argv[0] == "-m":
                sys.argv = [argv[1], *argv[2:]]
                runpy.run_module(argv[1], run_name="__main__", alter_sys=True)
            else:
                sys.argv = list(argv)
                runpy.run_path(argv[0], run_name="__main__")
    except SystemExit as e:
        rc = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    except BaseException as e:  # noqa: BLE001 - reported to the test
        rc, _ = 1, err.write(f"{type(e).__name__}: {e}")
    finally:
        sys.argv = saved
        GlobalHydra.instance().clear()
    return rc, err.getvalue().strip().splitlines()[-3:]

results = []
for alternatives in json.load(sys.stdin):
    tried = []
    for argv in alternatives:
        rc, tail = run(argv)
        tried.append({"argv": argv, "rc": rc, "tail": tail})
        if rc == 0:
            break
    results.append(tried)
print("\n@@RESULTS@@" + json.dumps(results))
"""


def _env() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("HYDRA_FULL_ERROR", "VS_LIGHTNING_DEBUG",
                                                             "VS_LIGHTNING_ROOT")}
    env["PYTHONPATH"] = str(REPO / "src") + os.pathsep + env.get("PYTHONPATH", "")
    env["OMP_NUM_THREADS"] = "1"
    return env


def _compose_batches(items: list[list[list[str]]]) -> list[list[dict]]:
    """Each item: alternative argvs; the result per item: what was tried, up to the first success.
    Identical items are composed once; items that import torch (``vs_lightning.export``) go to one
    worker, so that only one pays for the import."""
    if not items:
        return []
    unique = list(dict.fromkeys(json.dumps(i) for i in items))
    heavy = [k for k, u in enumerate(unique) if "vs_lightning.export" in u]
    light = [k for k in range(len(unique)) if k not in heavy]
    chunks = [light[k::WORKERS] for k in range(WORKERS)]
    chunks[0] = heavy + chunks[0]

    def work(chunk):
        p = subprocess.run([sys.executable, "-c", RUNNER], input="[" + ",".join(unique[k] for k in chunk) + "]",
                           cwd=REPO, env=_env(), capture_output=True, text=True, timeout=600)
        assert "@@RESULTS@@" in p.stdout, p.stderr[-3000:]
        return dict(zip(chunk, json.loads(p.stdout.split("@@RESULTS@@", 1)[1])))

    merged: dict[int, list[dict]] = {}
    with ThreadPoolExecutor(WORKERS) as pool:
        for part in pool.map(work, [c for c in chunks if c]):
            merged.update(part)
    return [merged[unique.index(json.dumps(i))] for i in items]


def _subprocess(cmd: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=REPO, env=_env(), capture_output=True, text=True, timeout=300)


def _hydra_variants(args: list[str]) -> list[list[str]]:
    """The overrides of a command line without ``-m``: a sweep ``k=a,b`` becomes one composition
    per value (the other sweeps at their first value); an optional launcher plugin that is not
    installed is left out (the job's config is still composed)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    args = [a for a in args if a not in ("-m", "--multirun")]
    try:
        import hydra_plugins.hydra_submitit_launcher  # noqa: F401
    except ImportError:  # the optional `slurm` extra
        args = [a for a in args if not a.startswith(("hydra/launcher=", "hydra.launcher."))]
    flags = [a for a in args if a.startswith("-")]
    plain = [a for a in args if not a.startswith("-")]
    try:
        parsed = OverridesParser.create().parse_overrides(plain)
    except Exception:  # noqa: BLE001 - Hydra reports its own grammar errors: compose as written
        return [args]
    sweeps = {i: list(o.sweep_string_iterator()) for i, o in enumerate(parsed)
              if o.is_sweep_override() and o.value_type is not None and o.value_type.name.endswith("CHOICE_SWEEP")}
    if not sweeps:
        return [args]

    def variant(choice: dict[int, str]) -> list[str]:
        out = [f"{parsed[i].get_key_element()}={choice[i]}" if i in sweeps else a for i, a in enumerate(plain)]
        return out + flags

    first = {i: v[0] for i, v in sweeps.items()}
    variants = [variant(first)]
    for i, values in sweeps.items():
        variants += [variant({**first, i: v}) for v in values[1:]]
    return variants


def _group_options(group: str) -> list[str]:
    folder = CONF / group
    return sorted(f.relative_to(folder).with_suffix("").as_posix() for f in folder.rglob("*.yaml"))


def _yaml_app_names(config: str) -> set[str]:
    """The top-level names a YAML program takes: its config groups (``model``, ``scene``, …) and
    its own keys (``tier``, ``seed``, …)."""
    doc = yaml.safe_load((CONF / f"{config}.yaml").read_text())
    names = {k for k in doc if k not in ("defaults", "hydra")}
    for entry in doc.get("defaults", []):
        keys = entry.keys() if isinstance(entry, dict) else [entry]
        names |= {str(k).replace("override ", "").split("@")[0].split("/")[0] for k in keys if k != "_self_"}
    return names


def _structured_app_names(module: str) -> set[str]:
    """The settings of a ``cli.structured_app`` module: its schema dataclass's fields (read from the
    source, so that nothing is imported)."""
    import ast

    tree = ast.parse((REPO / "src" / (module.replace(".", "/") + ".py")).read_text())
    schemas = {call.args[1].id for call in ast.walk(tree) if isinstance(call, ast.Call)
               and getattr(call.func, "id", None) == "structured_app" and len(call.args) > 1
               and isinstance(call.args[1], ast.Name)}
    return {node.target.id for cls in ast.walk(tree) if isinstance(cls, ast.ClassDef) and cls.name in schemas
            for node in cls.body if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)}


def _apps() -> list[tuple[list[str], set[str], bool]]:
    """(argv prefix, the names it takes, whether it has YAML config groups) of every program."""
    out = [([f"{c}.py"], _yaml_app_names(c), True) for c in ("train", "evaluate", "diagnose")]
    return out + [(["-m", m], _structured_app_names(m), False) for m in sorted(HYDRA_MODULES)]


def _default_options(config: str) -> dict[str, str]:
    """``{group: option}`` of a YAML program's defaults list (``evaluate``: scene → vssd/house, …)."""
    out = {}
    for entry in yaml.safe_load((CONF / f"{config}.yaml").read_text()).get("defaults", []):
        if isinstance(entry, dict):
            for k, v in entry.items():
                out[str(k).split("@")[0]] = str(v)
    return out


def _option_has(group: str, option: str, rest: str) -> bool:
    """Whether ``conf/<group>/<option>.yaml`` itself holds the dotted key ``rest`` (keys that come
    from its own defaults list are not looked up: False)."""
    path = CONF / group / f"{option}.yaml"
    node = yaml.safe_load(path.read_text()) if path.is_file() else None
    for part in rest.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def _keys(words: list[str]) -> list[str]:
    return [w.lstrip("+~").split("=", 1)[0] for w in words]


def _global_groups() -> set[str]:
    """Config groups whose options set keys anywhere (``# @package _global_``: ``experiment``)."""
    return {f.parent.relative_to(CONF).parts[0] for f in CONF.rglob("*.yaml")
            if f.parent != CONF and "@package _global_" in f.read_text().split("\n", 1)[0]}


def _yaml_has(config: str, dotted: str) -> bool:
    node = yaml.safe_load((CONF / f"{config}.yaml").read_text())
    for part in dotted.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def _override_plan(words: list[str]) -> tuple[list[str] | None, list[list[str]]]:
    """Where an inline run of overrides can belong: (the argv prefix of the first program where
    every key is found in the files it composes by default, or in the option the run selects —
    such runs are composed together with others; None if there is none, or if the run selects an
    option that sets keys anywhere) and every alternative to try alone: each program that takes
    all its top-level names, as written, then with an option selected for each dotted key of a
    config group the run does not select (the options whose file holds the key first)."""
    keys = _keys(words)
    tops = {k.split("@")[0].split(".")[0].split("/")[0] for k in keys}
    chosen = {k.split("@")[0]: w.split("=", 1)[1] for k, w in zip(keys, words) if "." not in k}
    bundle, alts = None, []
    for prefix, names, has_groups in _apps():
        if not tops <= names or (not has_groups and any((CONF / t).is_dir() for t in tops)):
            continue  # a config group's keys (`controller.…`) are the YAML programs'
        alts.append([*prefix, *words, "--cfg", "job"])
        dotted = [k.split(".", 1) for k in keys if "." in k] if has_groups else []
        if bundle is None and not (set(chosen) & _global_groups()):
            config = prefix[0][:-3] if has_groups else ""
            defaults = {**_default_options(config), **chosen} if has_groups else {}
            if all(_option_has(g, defaults[g], r) if (CONF / g).is_dir() and g in defaults else
                   not (CONF / g).is_dir() and _yaml_has(config, f"{g}.{r}") for g, r in dotted):
                bundle = prefix
        for group, rest in dotted:
            if group not in chosen and (CONF / group).is_dir():
                options = sorted(_group_options(group), key=lambda o: not _option_has(group, o, rest))
                alts += [[*prefix, f"{group}={o}", *words, "--cfg", "job"] for o in options]
    return bundle, alts


def _bundle(runs: list[tuple[object, list[str]]]) -> list[list[tuple[object, list[str]]]]:
    """Runs of overrides for one program packed into compositions whose keys do not collide (a
    key set twice, or a group selected in one run and set inside in another, is another bundle)."""
    bundles: list[tuple[set, set, list]] = []  # (full keys, group prefixes touched, runs)
    for owner, words in runs:
        keys = set(_keys(words))
        groups = {k.split(".", 1)[0].split("@")[0] for k in keys}
        for full, touched, members in bundles:
            if not (keys & full) and not ({k for k in keys if "." not in k} & touched) \
                    and not ({k for k in full if "." not in k} & groups):
                full |= keys
                touched |= groups
                members.append((owner, words))
                break
        else:
            bundles.append((set(keys), groups, [(owner, words)]))
    return [members for _, _, members in bundles]


def _params_has(key: str) -> bool:
    node = yaml.safe_load((REPO / "params.yaml").read_text())
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def _alternatives_of(value: str) -> list[str]:
    """``key=a|b|c`` in prose lists choices: each is checked."""
    return value.split("|") if "|" in value else [value]


def test_every_documented_command_composes():
    t0 = time.perf_counter()
    shown = collect()
    assert len(shown) > 40, f"only {len(shown)} commands found: is the collector broken?"
    compose_items: list[list[list[str]]] = []  # alternatives per composition
    compose_owner: list[tuple[Shown, str]] = []
    subprocess_jobs: list[tuple[Shown, list[str], str, list[str]]] = []  # (item, cmd, what, flags to find)
    bundled: dict[tuple, list] = {}  # program → inline override runs composed together

    for item in shown:
        if item.text in ALLOWED:
            continue
        w = item.words
        if item.inline_overrides:
            choices = [w]
            for k, word in enumerate(w):
                key, value = word.split("=", 1)
                if "|" in value:
                    choices = [[*c[:k], f"{key}={v}", *c[k + 1:]] for c in choices for v in _alternatives_of(value)]
            for c in choices:
                if all(_params_has(x.split("=", 1)[0]) for x in c):
                    continue  # dvc params (`render.trajectory=mixed`)
                bundle, alts = _override_plan(c)
                if not alts:
                    item.problems.append("no program takes these settings")
                    break
                if bundle is None:
                    compose_items.append(alts)
                    compose_owner.append((item, " ".join(c)))
                else:
                    bundled.setdefault(tuple(bundle), []).append(((item, alts), c))
        elif w[0] in ("python", "python3"):
            if len(w) > 2 and w[1] == "-m":
                module, args = w[2], w[3:]
                if module in ARGPARSE_MODULES:
                    flags = [a.split("=", 1)[0] for a in args if a.startswith("--")]
                    subprocess_jobs.append((item, [sys.executable, "-m", module, "--help"], "--help", flags))
                    continue
                if module not in HYDRA_MODULES:
                    item.problems.append(f"python -m {module}: not a known entry point (add it to HYDRA_MODULES "
                                         "or fix the doc)")
                    continue
                prefix = ["-m", module]
            elif len(w) > 1 and Path(w[1]).name in HYDRA_SCRIPTS and (REPO / w[1]).is_file():
                prefix, args = [w[1]], w[2:]
            elif len(w) > 1 and (REPO / w[1]).is_file():
                flags = [a.split("=", 1)[0] for a in w[2:] if a.startswith("--")]
                subprocess_jobs.append((item, [sys.executable, w[1], "--help"], "--help", flags))
                continue
            else:
                item.problems.append("no such script in the repository")
                continue
            if "--help" in args:
                compose_items.append([[*prefix, *args]])
                compose_owner.append((item, item.text))
                continue
            for v in _hydra_variants(args):
                compose_items.append([[*prefix, *v, "--cfg", "job"]])
                compose_owner.append((item, " ".join([*prefix, *v])))
        elif w[0] == "make":
            subprocess_jobs.append((item, ["make", "-n", *w[1:]], "make -n", []))
        elif w[0] == "dvc":
            rest = w[1:]
            chain = rest[:2] if rest and rest[0] in DVC_GROUPS else rest[:1]
            args = rest[len(chain):]
            flags = [a.split("=", 1)[0] for a in args if a.startswith("-")]
            subprocess_jobs.append((item, [str(Path(sys.executable).parent / "dvc"), *chain, "--help"],
                                    "dvc --help", flags))
            for k, a in enumerate(args):
                if a in ("-S", "--set-param") and k + 1 < len(args):
                    key, _, value = args[k + 1].partition("=")
                    if not _params_has(key):
                        item.problems.append(f"-S {key}: no such key in params.yaml")
                    elif key in ("train.extra", "evaluate.extra"):
                        extra = shlex.split(str(yaml.safe_load(value) or ""))
                        compose_items.append([[f"{key.split('.')[0]}.py", *extra, "--cfg", "job"]])
                        compose_owner.append((item, f"{key}: {' '.join(extra)}"))
            if chain == ["repro"]:
                stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
                for a in args:
                    if not a.startswith("-") and a not in stages:
                        item.problems.append(f"dvc repro {a}: no such stage in dvc.yaml")

    def run_job(job):
        item, cmd, what, flags = job
        p = _subprocess(cmd)
        if p.returncode != 0:
            item.problems.append(f"{what}: exit {p.returncode}: {(p.stderr or p.stdout).strip()[-300:]}")
            return
        help_text = p.stdout + p.stderr
        missing = [f for f in flags if f not in help_text]
        if missing:
            item.problems.append(f"{what} does not list {missing}")

    singles = len(compose_items)
    bundles = [(prefix, members) for prefix, runs in bundled.items() for members in _bundle(runs)]
    for prefix, members in bundles:
        compose_items.append([[*prefix, *(w for _, words in members for w in words), "--cfg", "job"]])
    with ThreadPoolExecutor(WORKERS) as pool:
        jobs = pool.map(run_job, subprocess_jobs)
        results = _compose_batches(compose_items)
        # a bundle that does not compose: its runs one by one, each with its alternatives
        retry = [m for (_, members), tried in zip(bundles, results[singles:]) if tried[-1]["rc"] != 0 for m in members]
        for (item, alts), words in retry:
            compose_owner.append((item, " ".join(words)))
        results = results[:singles] + _compose_batches([alts for (_, alts), _ in retry])
        list(jobs)
    for (item, what), tried in zip(compose_owner, results):
        if tried[-1]["rc"] != 0:
            item.problems.append(f"{what}: does not compose: {' | '.join(tried[0]['tail'])}")

    stale = sorted(set(ALLOWED) - {s.text for s in shown})
    assert not stale, f"ALLOWED lists commands no doc shows any more: {stale}"
    bad = [f"{s.where}: `{s.text}`: " + "; ".join(s.problems) for s in shown if s.problems]
    took = time.perf_counter() - t0
    print(f"{len(shown)} documented commands and override runs: {len(compose_items) + len(retry)} compositions "
          f"({len(bundles)} of them {sum(len(m) for _, m in bundles)} override runs together, {len(retry)} "
          f"composed again alone), "
          f"{len(subprocess_jobs)} other checks, in {took:.1f} s")
    assert not bad, f"{len(bad)} documented commands do not work:\n" + "\n".join(bad)


def test_the_collector_finds_commands_and_overrides(tmp_path, monkeypatch):
    """The collector itself: code blocks with continuations and comments, chained commands,
    inline commands and inline overrides; prose and Python blocks are not commands."""
    doc = tmp_path / "doc.md"
    doc.write_text(
        "Run `python evaluate.py scene=all` or `logger=wandb logger.wandb.offline=false`;\n"
        "not `T_c_cs = inv(T_w_c)` nor `VS_LIGHTNING_DEBUG=1`.\n\n"
        "```bash\n"
        "python train.py model=flownet \\\n    loss.beta=5e5   # the paper\n"
        "cd /data && dvc exp show && make test\n"
        "```\n\n```python\npython = 3\n```\n")
    monkeypatch.setattr(sys.modules[__name__], "DOCS", [doc])
    monkeypatch.setattr(sys.modules[__name__], "REPO", tmp_path)
    texts = [s.text for s in collect()]
    assert texts == ["python evaluate.py scene=all", "logger=wandb logger.wandb.offline=false",
                     "python train.py model=flownet loss.beta=5e5", "dvc exp show", "make test"]


def test_the_check_refuses_what_does_not_exist():
    """The compositions themselves: keys a config does not have, an unknown option, a flag a
    script does not take are refused (the settings the docs once showed wrongly)."""
    tried = _compose_batches([
        [["train.py", "logger=wandb", "logger.offline=false", "--cfg", "job"]],
        [["evaluate.py", "controller=pnp", "controller.ransac_iterations=500", "--cfg", "job"]],
        [["train.py", "model=flownet_huge", "--cfg", "job"]],
        [["-m", "vs_lightning.servo.live", "controller.nope=1", "--cfg", "job"]],
    ])
    assert [t[-1]["rc"] != 0 for t in tried] == [True] * 4, tried
    assert _override_plan(["walker.legs=4"])[1] == []  # no program takes it
