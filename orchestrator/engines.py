"""A system co-simulated by a chosen engine: its FMUs, the master of the engine, the result folder.

Engines (``ENGINES``), each for every system:

* ``"fmpy"``: this project's master (cosim/master.py), Gauss-Seidel or Jacobi as the system says;
* ``"model-exchange"``: the same master with our plant as the FMI 3.0 Model Exchange FMU, integrated by
  the master's solver between the communication points (cosim/me_component.py);
* ``"libcosim"``: the Open Simulation Platform's fixed-step master through the system's SSP package
  (interop/libcosim_engine.py; Jacobi-style, so the result folder records ``master.algorithm = "jacobi"``).

A ``Session`` holds one engine's master for many runs of systems of the same components (a sweep, a
study): ``session.simulate(system, folder)`` for each.  ``simulate`` is one run.  Every run writes the
same result folder through cosim/runner.py.  A new engine is a master class with ``run(system, sink,
progress) -> RunInfo``, ``guids`` and ``close()``, and one branch in ``Session``.
"""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Dict, List, Optional, Tuple, Union

if TYPE_CHECKING:    # the modules themselves are imported when a run starts: the CLI's --help stays fast
    from scara_cosim.cosim.columns import ColumnStore
    from scara_cosim.system.model import System
    from scara_cosim.system.scenario import Scenario

ENGINES = ("fmpy", "libcosim", "model-exchange")
Echo = Callable[[str], None]


def system_of(sc: Union["Scenario", "System"]) -> "System":
    """The system a scenario describes (a System as it is)."""
    from scara_cosim.system.model import System
    if isinstance(sc, System):
        return sc
    from scara_cosim.system.from_scenario import from_scenario
    return from_scenario(sc)


def check(engine: str, sc: Union["Scenario", "System"]) -> None:
    """UserError when ``engine`` cannot run the system here, before anything is written."""
    from scara_cosim.errors import UserError
    if engine not in ENGINES:
        raise UserError(f"engine {engine!r} is not one of {', '.join(ENGINES)}")
    system = system_of(sc)
    if engine == "libcosim":
        from scara_cosim.interop import libcosim_engine
        libcosim_engine.check(system)
    if engine == "model-exchange":
        plant = system.by_role("plant")
        if plant is None or not plant.ours:
            raise UserError("engine 'model-exchange' integrates our plant as a Model Exchange FMU; this system's "
                            "plant is " + ("another tool's FMU" if plant is not None else "missing")
                            + ": run it with the engine fmpy or libcosim")
        from scara_cosim.plant import model_exchange
        why = model_exchange.refusal(plant.values)
        if why is not None:
            raise UserError(f"engine 'model-exchange': {why}")
        try:
            import scipy.integrate  # noqa: F401
        except ImportError:
            raise UserError("engine 'model-exchange' integrates the plant with scipy, which is not installed: "
                            "pip install 'scara-cosim[model-exchange]' (or pip install scipy)") from None


def ran(engine: str, sc: Any) -> Any:
    """The scenario as ``engine`` runs it (and scenario.toml records it): libcosim's is Jacobi-style."""
    if engine == "libcosim":
        from scara_cosim.interop import libcosim_engine
        return libcosim_engine.as_jacobi(sc)
    return sc


class Session:
    """One engine's master for many runs of systems of the same components (instances reused, reset in
    between).  ``fmus``: the folder of our models' FMUs (default: built when missing or stale; ``quiet``:
    without saying so), or ``paths``: model name -> FMU file of each."""

    def __init__(self, engine: str = "fmpy", fmus: Optional[Path] = None, echo: Echo = lambda line: None,
                 quiet: bool = True, paths: Optional[Dict[str, Path]] = None):
        self.engine, self.fmus, self.echo, self.quiet = engine, fmus, echo, quiet
        self.master: Any = None
        self._key: Optional[Tuple] = None
        self._paths: Optional[Dict[str, Path]] = dict(paths) if paths is not None else None

    def our_fmus(self) -> Dict[str, Path]:
        """Our models' FMU files for this engine (built when missing or stale)."""
        if self._paths is None:
            from scara_cosim.errors import UserError
            from scara_cosim.fmutools import build
            from scara_cosim.fmutools.fmu_files import default_paths
            try:
                if self.engine == "model-exchange":
                    from scara_cosim.fmutools import build_me
                    folder = build_me.ensure_fmus(self.fmus, self.quiet)
                else:
                    folder = build.ensure_fmus(self.fmus, self.quiet)
            except build.BuildError as exc:
                raise UserError(str(exc)) from None
            self._paths = default_paths(folder)
        return self._paths

    def prepare(self, sc: Union["Scenario", "System"]) -> "System":
        """The system as this engine runs it: our models' FMU files filled in, the plant as Model Exchange
        (engine model-exchange), Jacobi on libcosim's fixed grid (engine libcosim)."""
        system = system_of(sc)
        check(self.engine, system)
        if any(c.fmu is None for c in system.components):
            system = system.with_fmus(self.our_fmus())
        if self.engine == "model-exchange":
            system = replace(system, components=tuple(replace(c, interface="me") if c.role == "plant" else c
                                                      for c in system.components))
        if self.engine == "libcosim":
            from scara_cosim.interop import libcosim_engine
            system = libcosim_engine.as_run(system, self.echo)
        return system

    def _open(self, system: "System") -> Any:
        key = tuple((c.name, str(c.fmu), c.interface) for c in system.components)
        if self.master is not None and key != self._key:
            self.master.close()
            self.master = None
        if self.master is None:
            if self.engine == "libcosim":
                from scara_cosim.interop import libcosim_engine
                self.master = libcosim_engine.LibcosimMaster(system, echo=self.echo)
            else:
                from scara_cosim.cosim.master import Master
                self.master = Master(system, echo=self.echo)
            self._key = key
        return self.master

    def simulate(self, sc: Union["Scenario", "System"], folder: Optional[Path], progress_bar: bool = False,
                 store: Optional["ColumnStore"] = None, prepared: bool = False,
                 early_stop: Union[bool, float] = False) -> Dict[str, Any]:
        """Co-simulate one system; write the result folder (None: nothing); return the summary.
        ``early_stop``: the run ends once its outcome is decided (cosim/decide.py; runner.simulate)."""
        from scara_cosim.cosim import runner
        from scara_cosim.system.model import System
        system = sc if prepared and isinstance(sc, System) else self.prepare(sc)
        return runner.simulate(system, folder, self._open(system), progress_bar=progress_bar, store=store,
                               early_stop=early_stop)

    def close(self) -> None:
        """Terminate and free the instances."""
        if self.master is not None:
            self.master.close()
            self.master = None

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def simulate(sc: Union["Scenario", "System"], folder: Optional[Path], engine: str = "fmpy",
             fmus: Optional[Path] = None, echo: Echo = lambda line: None, progress_bar: bool = False,
             quiet: bool = True, store: Optional["ColumnStore"] = None,
             early_stop: Union[bool, float] = False) -> Dict[str, Any]:
    """Co-simulate one system (or the scenario's) with ``engine``; write the result folder (None: nothing);
    return the summary.

    ``store``: every row also kept in memory (the API's ``Result.data``); ``early_stop``: the run ends
    once its outcome is decided (cosim/decide.py).  ``fmus``: our models' FMUs
    (default: built when missing or stale, saying so on stderr unless ``quiet``); ``echo`` gets the
    system's warnings and notes and the FMUs' messages.  Bad input is refused (UserError) before
    anything is written, and FMUs that cannot be used leave no empty result folder behind."""
    from scara_cosim.cosim import runner

    created = _missing_folders(folder) if folder is not None else []
    session = Session(engine, fmus, echo, quiet)
    try:
        system = session.prepare(sc)
        if folder is not None:
            runner.prepare_folder(folder)
        session._open(system)            # the FMUs opened (and refused in one line) before any warning is said
    except BaseException:
        session.close()
        _remove_empty(created)
        raise
    for w in system.warnings:
        echo(f"warning: {w}")
    for n in system.notes:
        echo(f"note: {n}")
    with session:
        return session.simulate(system, folder, progress_bar=progress_bar, store=store, prepared=True,
                                early_stop=early_stop)


def _missing_folders(folder: Path) -> List[Path]:
    """``folder`` and those of its parents that do not exist yet, deepest first."""
    missing, p = [], Path(folder)
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    return missing


def _remove_empty(folders: List[Path]) -> None:
    for p in folders:
        try:
            p.rmdir()
        except OSError:
            return
