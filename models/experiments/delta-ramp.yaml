# The seed program's delta ramp: the Brownian strength raised by 0.25 every 10 s during each run,
# from 15 at the start to 22.25 at 290 s. The events are added to every run of the experiment.
model: models/varela.lqa
time: 300
seeds: [1, 2, 3, 4]
window: [100, 300]
events:
  - 'at 10 every 10: world.brownian += 0.25'
out: runs/delta-ramp
