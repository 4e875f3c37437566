# The seed program's population sweep: the substrate placed at the start lowered from 700 to 520
# in steps of 30. 'lqa stats runs/population' prints the mean S, L and bonds of each population and
# their RMSD and NRMSD against the first (700): how far the organisation moves when its medium shrinks.
model: models/varela.lqa
time: 200
seeds: [1, 2, 3, 4]
window: [100, 200]
zip:
  place.S: [700, 670, 640, 610, 580, 550, 520]
out: runs/population
