"""The embedded example used by ``knee-ocp demo`` until the default lower-limb model lands."""
