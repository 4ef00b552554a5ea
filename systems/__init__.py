"""Drake LeafSystems of safl and the fuzzy-network math they wrap."""
