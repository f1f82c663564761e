"""Plots of slew solutions (:mod:`.slew`), estimation runs (:mod:`.estimation`) and the shared all-sky view and animation (:mod:`.sky`)."""
