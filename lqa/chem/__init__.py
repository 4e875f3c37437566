"""The chemistry: what kind a rule is, rules compiled to plans, mass, the bond graph, closure."""
