"""Musculoskeletal models: the immutable Model, its Data, and the OpenSim importer."""

from knee_ocp.model.model import Data, Model, build_model
from knee_ocp.model.osim import read_osim


def load_osim(path) -> Model:
    """Import an OpenSim ``.osim`` model (3.x or 4.x format) as a :class:`Model`."""
    return build_model(read_osim(path))


__all__ = ["Model", "Data", "build_model", "read_osim", "load_osim"]
