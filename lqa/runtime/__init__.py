"""The run: the one run loop, lqa run's operations, events, observables, the files a run writes."""
