"""companion: the companion-computer side — trajectory automaton, load controller, mass estimator."""
