"""The simulators by name, each behind the :class:`~lfsynth.simulation.contract.Simulator`
contract: ``gantry``, ``lytro``, ``raytrix`` and ``scanner``."""

from __future__ import annotations

from types import MappingProxyType

from lfsynth.simulation import gantry, lytro, raytrix, scanner
from lfsynth.simulation.contract import Simulator

#: Every simulator, by name (read-only).
SIMULATORS = MappingProxyType(
    {s.name: s for s in (gantry.SIMULATOR, lytro.SIMULATOR, raytrix.SIMULATOR, scanner.SIMULATOR)}
)


def simulator(name: str) -> Simulator:
    """The simulator called ``name``; ValueError names the known ones."""
    try:
        return SIMULATORS[name]
    except KeyError:
        raise ValueError(f"unknown simulator {name!r} ({', '.join(simulator_names())})") from None


def simulator_names() -> list[str]:
    """The simulators' names, in registry order."""
    return list(SIMULATORS)
