# Does inertia explain why disc links close around the catalyst sooner than the liquid's square links?
# models/varela-spheres.lqa with `dynamics langevin` (the same D and damping 0.5: velocities keep half
# their value after a second, as in the liquid engine), 16 seeds, the observables of
# models/experiments/varela-spheres-seeds.yaml. docs/spheres.md, "Varela's chemistry with disc links".
# The variant model is the shipped one with one line added; from the repository root:
#   mkdir -p runs && sed 's/^    boundary walls$/&\n    dynamics langevin/' models/varela-spheres.lqa > runs/varela-spheres-langevin.lqa
#   lqa sweep models/experiments/varela-spheres-langevin.yaml --workers 1
model: runs/varela-spheres-langevin.lqa
time: 40
seeds: 16
window: [20, 40]
summary: [final(L), final(bonds)]
out: runs/varela-spheres-langevin
