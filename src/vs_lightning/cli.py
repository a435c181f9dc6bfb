"""One error style for every command line entry point.

The project's own errors (:class:`~vs_lightning.errors.VSLightningError`: bad files, bad
settings) print one line, ``error: <message>``, and exit with status 2 — no traceback, even
when the error was raised inside a Hydra ``instantiate`` call or a DataLoader worker, which
wrap it. Unexpected exceptions keep their traceback (they are bugs to report).

``VS_LIGHTNING_DEBUG=1`` in the environment (or ``debug=true`` on a Hydra command line)
re-raises our errors too, with the full traceback.
"""
from __future__ import annotations

import functools
import os
import sys
from pathlib import Path
from typing import Any, Callable

from vs_lightning.errors import VSLightningError

EXIT_USER_ERROR = 2


def debug_enabled(cfg: Any = None) -> bool:
    """Whether full tracebacks were asked for (``VS_LIGHTNING_DEBUG=1`` or ``cfg.debug``)."""
    if os.environ.get("VS_LIGHTNING_DEBUG", "").lower() in ("1", "true", "yes"):
        return True
    try:
        return bool(cfg is not None and cfg.get("debug", False))
    except Exception:  # not a mapping
        return False


def user_error(exc: BaseException) -> VSLightningError | None:
    """Our error: ``exc`` itself or one it was raised ``from`` (Hydra's InstantiationException
    wraps the constructor's error that way), else ``None``."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, VSLightningError):
            return exc
        exc = exc.__cause__
    return None


def error_line(exc: VSLightningError) -> str:
    """The one line to print. A DataLoader worker re-raises our error with the worker's whole
    traceback in the message; keep the original message only."""
    msg = str(exc)
    if "Original Traceback" in msg:
        last = [ln for ln in msg.strip().splitlines() if ln.strip()][-1]
        msg = last.split("VSLightningError: ", 1)[-1]
    return f"error: {msg}"


def report_user_error(exc: BaseException, cfg: Any = None) -> int | None:
    """Print ``exc`` as one line if it is (or wraps) our error and debug is off; returns the exit
    status to use, or ``None`` if the caller should re-raise."""
    err = user_error(exc)
    if err is None or debug_enabled(cfg):
        return None
    print(error_line(err), file=sys.stderr)
    return EXIT_USER_ERROR


def status_or_raise(exc: BaseException) -> int:
    """For a ``main(argv) -> int``'s ``except Exception as exc: return status_or_raise(exc)``:
    our error → one line, :data:`EXIT_USER_ERROR`; anything else is re-raised with its traceback."""
    status = report_user_error(exc)
    if status is None:
        raise exc
    return status


def exits_on_user_error(fn: Callable) -> Callable:
    """Decorator for an entry point ``fn(cfg_or_argv)``: our errors → one line + exit 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except Exception as exc:  # noqa: BLE001 - only ours are swallowed, see report_user_error
            status = report_user_error(exc, args[0] if args else None)
            if status is None:
                raise
            sys.exit(status)

    return wrapper


def config_group_options(config_dirs: list[Path], group: str) -> list[str] | None:
    """The options of config group ``group`` (``scene``: ``all``, ``vssd/house``, …: every YAML
    file below ``<dir>/scene/``, without its suffix) over ``config_dirs``; ``None`` if no dir
    has that group."""
    options, found = set(), False
    for root in config_dirs:
        folder = Path(root) / group
        if folder.is_dir():
            found = True
            options |= {f.relative_to(folder).with_suffix("").as_posix() for f in folder.rglob("*.yaml")}
    return sorted(options) if found else None


def check_config_group_overrides(config_dir: str | os.PathLike, argv: list[str]) -> None:
    """Raise our error for a ``group=option`` override whose option does not exist (``scene=vssd/castle``,
    ``controller=magic``): Hydra would print its search-path dump and exit 1. ``config_dir`` is
    the app's config folder; ``--config-dir`` adds one, as it does for Hydra. What this cannot
    judge (an unparsable line, ``--config-path``, ``hydra.searchpath``, glob sweeps) is left to Hydra."""
    from hydra._internal.utils import get_args_parser
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        args, _ = get_args_parser().parse_known_args(argv)
        overrides = OverridesParser.create().parse_overrides(args.overrides)
    except BaseException:  # noqa: BLE001 - argparse exits, Hydra's grammar raises: Hydra reports both itself
        return
    if args.config_path or any(o.key_or_group.startswith("hydra.searchpath") for o in overrides):
        return
    dirs = [Path(config_dir)] + ([Path(args.config_dir)] if args.config_dir else [])
    for o in overrides:
        if o.is_delete() or o.is_hydra_override() or "." in o.key_or_group:
            continue
        options = config_group_options(dirs, o.key_or_group)
        if options is None:  # a plain key, not a group
            continue
        try:
            values = list(o.sweep_string_iterator()) if o.is_sweep_override() else [o.get_value_element_as_str()]
        except Exception:  # noqa: BLE001 - a glob or range sweep needs Hydra's config loader
            continue
        bad = [v for v in values if v not in options and v != "null"]
        if bad:
            raise VSLightningError(f"{o.key_or_group}={bad[0]}: config group '{o.key_or_group}' has no option "
                                   f"'{bad[0]}'; expected one of {', '.join(options)}")


def closest_keys(key: str, known: list[str], n: int = 3) -> list[str]:
    """Up to ``n`` of ``known`` (dotted setting names) closest to ``key`` (difflib's ratio, 0.6 or
    more), the closest first: by the whole name, and by the last part (``width`` → ``camera.width``)."""
    import difflib

    scored: dict[str, float] = {}
    for k in known:
        for a, b in ((key, k), (key.rsplit(".", 1)[-1], k.rsplit(".", 1)[-1])):
            r = difflib.SequenceMatcher(None, a, b).ratio()
            if r >= 0.6:
                scored[k] = max(scored.get(k, 0.0), r - 0.01 * k.count("."))  # a tie: the shorter path
    return [k for k, _ in sorted(scored.items(), key=lambda kv: (-kv[1], kv[0]))[:n]]


def setting_names(cfg: Any, depth: int = 3) -> list[str]:
    """The dotted names of a config's settings, down to ``depth`` levels (``tier``, ``camera``,
    ``camera.width``, …)."""
    from omegaconf import DictConfig

    out: list[str] = []

    def walk(node, prefix, level):
        for k in node.keys() if isinstance(node, DictConfig) else ():
            name = f"{prefix}{k}"
            out.append(name)
            if level < depth:
                child = node._get_node(k)
                if isinstance(child, DictConfig) and not child._is_none() and not child._is_missing():
                    walk(child, name + ".", level + 1)

    walk(cfg, "", 1)
    return out


def unknown_key_error(override: str, key: str, where: str, known: list[str], help_cmd: str) -> VSLightningError:
    """Our error for ``key=…`` (``override``) naming no setting of ``where``: the closest known
    settings (:func:`closest_keys`), or, with none close, where the list is."""
    near = closest_keys(key, known)
    hint = (f"did you mean {' or '.join(near)}?" if near else "no setting is close to it")
    return VSLightningError(f"{override}: no setting '{key}' in {where}; {hint} "
                            f"({help_cmd} lists every setting)")


def help_command(name: str) -> str:
    """The command that lists this program's settings: ``python evaluate.py --help``, ``python -m
    vs_lightning.report --help`` (from how it was started), else ``NAME --help``."""
    spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    if spec is not None and spec.name and spec.name != "__main__":
        return f"python -m {spec.name.removesuffix('.__main__')} --help"
    if sys.argv and sys.argv[0].endswith(".py"):
        return f"python {Path(sys.argv[0]).name} --help"
    return f"{name} --help"


def _yaml_top_keys(config_file: Path) -> set[str] | None:
    """The top-level keys a primary YAML config surely has: its own keys and its defaults list's
    groups (and packages); ``None`` if the file cannot be read."""
    import yaml

    try:
        data = yaml.safe_load(config_file.read_text()) or {}
    except (OSError, yaml.YAMLError):
        return None
    if not isinstance(data, dict):
        return None
    keys = {str(k) for k in data if k != "defaults"}
    for entry in data.get("defaults") or []:
        if isinstance(entry, dict):
            for group in entry:
                group = str(group).split()[-1]  # "override group" → group
                keys.add(group.split("@", 1)[-1] if "@" in group else group.split("/", 1)[0])
    return keys


def check_plain_key_overrides(config_dir: str | os.PathLike, config_name: str, argv: list[str]) -> None:
    """Raise our error for a plain ``key=value`` override whose key names no setting of the
    composed config (``tiers=easy``, ``episodes_per_scene=3``): Hydra would print its
    "Could not override" message and exit 1. Only top-level keys are judged (a dotted key, a
    ``+key``/``++key``/``~key`` override and ``hydra.*`` are left to Hydra). A key the primary
    YAML file or its defaults list names is known at once; any other is looked up in the config
    Hydra composes from the command line's group and ``+`` overrides (so a ``_global_`` preset's
    keys count), which costs one composition, on the error path only."""
    from hydra._internal.utils import get_args_parser
    from hydra.core.override_parser.overrides_parser import OverridesParser

    try:
        args, _ = get_args_parser().parse_known_args(argv)
        overrides = OverridesParser.create().parse_overrides(args.overrides)
    except BaseException:  # noqa: BLE001 - argparse exits, Hydra's grammar raises: Hydra reports both itself
        return
    if args.config_path or args.config_dir or any(o.key_or_group.startswith("hydra.") for o in overrides
                                                    if o.is_add() or o.is_force_add()):
        return
    name = args.config_name or config_name
    known = _yaml_top_keys(Path(config_dir) / f"{name}.yaml")
    if known is None:
        return
    plain = [o for o in overrides if o.type.name == "CHANGE" and not o.is_hydra_override()
             and "." not in o.key_or_group and "/" not in o.key_or_group and o.package is None
             and config_group_options([Path(config_dir)], o.key_or_group) is None]
    suspects = [o for o in plain if o.key_or_group not in known]
    if not suspects:
        return
    # composed with what shapes the config (group choices, additions, deletions); plain values do not
    shaping = [o.input_line for o in overrides if o not in plain and not o.is_hydra_override()
               and not o.is_sweep_override() and o.input_line]
    try:
        from hydra import compose, initialize_config_dir

        with initialize_config_dir(config_dir=str(Path(config_dir).resolve()), version_base="1.3"):
            cfg = compose(name, overrides=shaping)
    except BaseException:  # noqa: BLE001 - a config Hydra cannot compose: Hydra reports it itself
        return
    for o in suspects:
        if o.key_or_group not in cfg.keys():  # keys(): a mandatory (???) setting is one too
            raise unknown_key_error(o.input_line or o.key_or_group, o.key_or_group, f"{name}'s config",
                                    setting_names(cfg), help_command(name))


def checks_config_groups(config_dir: str | os.PathLike, config_name: str | None = None) -> Callable:
    """Decorator for a ``@hydra.main`` entry point: before Hydra composes anything, an unknown
    config-group option on the command line (:func:`check_config_group_overrides`) or an unknown
    plain key (:func:`check_plain_key_overrides`: ``tiers=easy``) prints one line, ``error: …``,
    and exits with :data:`EXIT_USER_ERROR`. ``config_name``: the app's primary config (default:
    the one its ``@hydra.main`` names)."""

    def decorate(hydra_main: Callable) -> Callable:
        name = config_name
        if name is None:  # what @hydra.main(config_name=…) was given (its wrapper's closure)
            import inspect

            try:
                name = inspect.getclosurevars(hydra_main).nonlocals.get("config_name")
            except TypeError:  # not a plain function
                name = None

        @functools.wraps(hydra_main)
        def wrapper(cfg_passthrough=None):
            if cfg_passthrough is None:  # a command line (a passed config was composed already)
                try:
                    check_config_group_overrides(config_dir, sys.argv[1:])
                    if name:
                        check_plain_key_overrides(config_dir, name, sys.argv[1:])
                except VSLightningError as exc:
                    print(error_line(exc), file=sys.stderr)
                    sys.exit(EXIT_USER_ERROR)
                return hydra_main()
            return hydra_main(cfg_passthrough)

        return wrapper

    return decorate


def check_structured_overrides(name: str, schema: type, argv: list[str]) -> None:
    """Raise our error for a ``key=value`` override naming no field of the dataclass ``schema``
    (at any depth: ``camra.width`` as well as ``episodes_per_scene``), with the closest fields;
    ``+``/``++``/``~`` and ``hydra.*`` overrides, and what Hydra cannot parse, are left to Hydra."""
    from hydra._internal.utils import get_args_parser
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from omegaconf import DictConfig, OmegaConf

    try:
        args, _ = get_args_parser().parse_known_args(argv)
        overrides = OverridesParser.create().parse_overrides(args.overrides)
        cfg = OmegaConf.structured(schema)
    except BaseException:  # noqa: BLE001 - argparse exits, Hydra's grammar raises: Hydra reports both itself
        return
    if args.config_name or args.config_dir or args.config_path:  # a YAML preset may add keys
        return
    for o in overrides:
        if o.type.name != "CHANGE" or o.is_hydra_override() or o.package is not None:
            continue
        node, parts = cfg, o.key_or_group.split(".")
        for k, part in enumerate(parts):
            if (not isinstance(node, DictConfig) or node._is_none() or node._is_missing()
                    or node._metadata.object_type in (None, dict)):
                break  # a value, None, a list or an open dict (a Dict field) below: Hydra judges the rest
            if part not in node.keys():  # keys(): a mandatory (???) setting is one too
                raise unknown_key_error(o.input_line or o.key_or_group, ".".join(parts[:k + 1]), f"{name}'s settings",
                                        setting_names(cfg, depth=len(parts)), help_command(name))
            node = node._get_node(part)


#: a mandatory value of a structured config (OmegaConf's ``MISSING``, without importing it)
MISSING = "???"


def register_structured_config(name: str, schema: type, doc: str = "") -> None:
    """Store ``schema`` in Hydra's ConfigStore as the primary config ``name``: its fields are the
    settings; Hydra writes nothing (no outputs/<date>/ folder, no .hydra/, no log file) and does
    not change directory; ``--help`` prints ``doc`` and the settings. A YAML preset can start
    ``defaults: [NAME, _self_]`` (``--config-dir DIR --config-name PRESET``)."""
    from hydra.core.config_store import ConfigStore

    store = ConfigStore.instance()
    store.store(name=f"{name}_settings", node=schema)
    template = (doc.strip() + "\n\n" if doc else "") + "== Settings (key=value) ==\n\n$CONFIG\nHydra's own options: --hydra-help\n"
    store.store(name=name, node={
        "defaults": [f"{name}_settings", "_self_",
                     {"override hydra/job_logging": "none"}, {"override hydra/hydra_logging": "none"}],
        "hydra": {"run": {"dir": "."}, "output_subdir": None, "job": {"chdir": False},
                  "help": {"app_name": name, "template": template}},
    })


def structured_app(name: str, schema: type, shorthand: Callable[[list[str]], list[str]] | None = None) -> Callable:
    """Decorator: ``fn(cfg)`` becomes a Hydra app on the dataclass ``schema``.

    The schema is registered in Hydra's ConfigStore as ``name`` (:func:`register_structured_config`:
    no YAML file needed, so it works from an installed package): ``key=value`` overrides are
    type-checked, ``--help`` shows the module's docstring and the settings, ``--cfg job`` works,
    nothing is written to the working directory, missing mandatory settings are named, and our
    errors print one line and exit 2 (:func:`exits_on_user_error`). The returned ``main(argv=None)``
    takes the overrides (default ``sys.argv[1:]``); ``shorthand`` may first rewrite them (e.g. a
    positional ``ROOT`` → ``root=ROOT``).
    """

    def decorate(fn: Callable) -> Callable:
        @functools.wraps(fn)
        def checked(cfg):
            from omegaconf import OmegaConf

            missing = sorted(OmegaConf.missing_keys(cfg))
            if missing:
                raise VSLightningError(f"{name}: {', '.join(k + '=...' for k in missing)} required")
            return fn(cfg)

        @functools.wraps(fn)
        def main(argv: list[str] | None = None) -> int:
            import hydra  # here, not at import: importing the module stays light

            register_structured_config(name, schema, sys.modules[fn.__module__].__doc__ or "")
            app = hydra.main(version_base="1.3", config_path=None, config_name=name)(exits_on_user_error(checked))
            args = sys.argv[1:] if argv is None else list(argv)
            if shorthand is not None:
                args = shorthand(args)
            try:  # an unknown key: our one line, not Hydra's "Could not override" (exit 1)
                check_structured_overrides(name, schema, args)
            except VSLightningError as exc:
                if os.environ.get("VS_LIGHTNING_DEBUG", "").lower() in ("1", "true", "yes"):
                    raise
                print(error_line(exc), file=sys.stderr)
                sys.exit(EXIT_USER_ERROR)
            saved = sys.argv
            sys.argv = [saved[0] if saved else name, *args]
            try:
                app()
            finally:
                sys.argv = saved
            return 0

        return main

    return decorate
