"""Matching and scheduling of reactions among touching bodies: what any engine of bodies in continuous
space shares, whatever moves its bodies (pymunk in the liquid engine; a compiled integrator next).

:class:`ContactChemistry` is a mixin. It finds the partners a contact rule needs among a hub's
``touching`` bodies, walks bonded complexes for graph rules, draws exponential waiting times for
rated rules (memoryless: redrawn when contacts change), and fires what is due. It knows bodies only
as particles with ``uid``, ``kind``, ``alive``, ``version``, ``touching`` (a dict of partners, in the order
contacts began: never a set of objects, whose order is their addresses') and ``bonds`` (a
dict: partner -> bond); it never touches a physics library.

The host engine sets ``plan`` (lqa.chem.compile.Program), ``model``, ``types``, ``rng``, ``t``, ``dt`` and
``events``, calls :meth:`_init_chemistry` once the plan is made, queues contacts that begin into
``_candidates`` and calls :meth:`_react_contacts` and :meth:`_fire_due` each step; and it provides
the hooks that change bodies: ``_transform`` (destroy, convert, create), ``_angles_ok``, ``_bond``,
``_unbond`` and ``_position``.
"""
from __future__ import annotations

import heapq
import math
from typing import Protocol

from lqa.chem import bonds as bondgraph
from lqa.chem.compile import BondPlan, ContactPlan, GraphPlan, Transform

class Particle(Protocol):
    """What the matching needs of a body: who it is, what it is, and what it touches and is bonded to."""

    uid: int
    kind: int
    alive: bool
    version: int  # bumped when it changes: schedule entries made before are stale
    touching: dict  # partner -> anything, in a reproducible order (not a set: see spheres.Body)
    bonds: dict


EXP_POOL = 4096  # exponential waiting times drawn at once
PAIR_EVENT = -2  # schedule tag of a bonded-pair rule's event (A.B -> ...); -1 is spontaneous


class ContactChemistry:
    """Contact rules, graph rules, bonded-pair rules and rated rules, over particles that touch."""

    def _init_chemistry(self) -> None:
        """The matching and scheduling state; the host calls it once ``self.plan`` is compiled."""
        self._seq = 0
        self._candidates: list[tuple] = []  # contacts begun this step
        self._retry: list[tuple] = []  # hubs that fired: try again next step
        self._schedule: list[tuple] = []  # (time, seq, tag, particle, version)
        self._rate_armed: dict[tuple[int, int], int] = {}  # (hub uid, plan index) -> schedule seq of its entry
        self._armed_by_uid: dict[int, list[int]] = {}  # hub uid -> plan indices armed, for O(1) disarming
        self._pair_events: dict[int, tuple] = {}  # schedule seq -> (other body, its version, the bond)
        self._firing = False  # inside _fire_due: bonded pairs due "at once" wait for the next step
        self._exp_pool: list[float] = []  # (a list: a numpy element costs more to read than the division)
        self._exp_next = 0
        self._index_plan()

    # ---- what the host engine provides -------------------------------------------------------
    def _transform(self, index: int, tr: Transform, bodies: list, keep_bonds: bool = False,
                   thermal_start: bool = True) -> list:
        """Destroy, convert and create as ``tr`` says; returns the bodies created."""
        raise NotImplementedError

    def _angles_ok(self, a, b, min_angle: float) -> bool:
        """Whether a bond a-b would keep every bond angle at ``a`` at least ``min_angle`` degrees."""
        raise NotImplementedError

    # ---- bonding, the same on every host: valence, the ring guard, the angle guard ------------
    def _try_bond(self, plan: BondPlan, a, b) -> bool:
        """A bonding rule's bond, if valence, the ring guard and the angle guard allow it."""
        valence = self.types[plan.kind].valence
        if b in a.bonds or len(a.bonds) >= valence or len(b.bonds) >= valence:
            return False
        # A ring of N bodies closes over a path of N - 1 bonds: forbid paths shorter than min_ring - 1.
        if bondgraph.closes_small_ring(a, b, plan.min_ring):
            self._guard_blocked[(min(a.uid, b.uid), max(a.uid, b.uid))] = (a, b)
            return False
        if plan.min_angle and not (self._angles_ok(a, b, plan.min_angle) and self._angles_ok(b, a, plan.min_angle)):
            # Geometry changes without a contact event: such pairs are retried a few times a second.
            self._angle_blocked[(min(a.uid, b.uid), max(a.uid, b.uid))] = (a, b)
            return False
        self._bond(a, b)
        self.events[plan.index] += 1
        return True

    def _bond(self, a, b, spec_kind: int | None = None) -> None:
        raise NotImplementedError

    def _unbond(self, a, b) -> None:
        raise NotImplementedError

    def _position(self, p) -> tuple[float, float]:
        raise NotImplementedError

    # ---- matching, firing and scheduling ------------------------------------------------------
    def _match(self, plan: ContactPlan, hub: Particle, reacted: set) -> list[Particle] | None:
        """Partners of ``hub`` that satisfy a contact rule (in contact order), or None."""
        partners = plan.partners
        if len(partners) == 1 and partners[0][1] == 1:  # one partner (A + B -> ...): the first that fits
            kind = partners[0][0]
            for q in hub.touching:
                if q.kind == kind and q.alive and q.uid not in reacted:
                    return [hub, q]
            return None
        chosen: list[Particle] = []
        for kind, need in partners:
            got = [q for q in hub.touching if q.kind == kind and q.uid not in reacted and q.alive]
            if len(got) < need:
                return None
            chosen += got[:need]
        # Slots after the hub are in the rule's order, grouped by kind like plan.partners.
        return self._order_slots(plan.transform, hub, chosen, plan.partners)

    @staticmethod
    def _order_slots(tr: Transform, hub: Particle, chosen: list[Particle], partners) -> list[Particle]:
        if len(chosen) == 1:  # one partner (A + B -> ...): its slot is the only one after the hub
            return [hub, chosen[0]]
        pools: dict[int, list[Particle]] = {}
        i = 0
        for kind, need in partners:
            pools[kind] = chosen[i:i + need]
            i += need
        return [hub] + [pools[k].pop(0) for k in tr.slots[1:]]

    def _apply(self, index: int, tr: Transform, bodies: list[Particle]) -> None:
        """Carry out a reaction on its reactant bodies: keep, convert, destroy, create."""
        self._transform(index, tr, bodies)
        self.events[index] += 1

    def _slot_ok(self, gp: GraphPlan, slot: int, p: Particle) -> bool:
        """Does body p pass the guards of its reactant slot, and has it the valence for the bonds made?"""
        for g in gp.guards:
            if g.slot == slot:
                x = len(p.bonds) if g.what == "bonds" else bondgraph.cluster_size(p)
                if not g.holds(x):
                    return False
        made = sum((a == slot) + (b == slot) for a, b, _ in gp.make)
        if made:
            broken = sum((a == slot) + (b == slot) for a, b in gp.breaks)
            if len(p.bonds) - broken + made > self.types[gp.after_kind(slot)].valence:
                return False
        return True

    def _fill(self, gp: GraphPlan, group: tuple[int, ...], bodies: list, used: set, reacted: set) -> bool:
        """The rest of a complex: each body bonded to the one before, of its slot's kind."""
        for prev, slot in zip(group, group[1:]):
            kind = gp.slots[slot]
            found = next((q for q in bodies[prev].bonds if q.kind == kind and q not in used and q.alive
                          and q.uid not in reacted and self._slot_ok(gp, slot, q)), None)
            if found is None:
                return False
            bodies[slot] = found
            used.add(found)
        return True

    def _match_graph(self, gp: GraphPlan, hub: Particle, reacted: set) -> list[Particle] | None:
        """Reactant bodies for a graph rule with this hub (heads in contact order), or None."""
        if hub.kind != gp.hub or not self._slot_ok(gp, 0, hub):
            return None
        bodies: list = [None] * len(gp.slots)
        bodies[0] = hub
        used = {hub}
        if not self._fill(gp, gp.complexes[0], bodies, used, reacted):
            return None
        for group in gp.complexes[1:]:
            head = group[0]
            kind = gp.slots[head]
            for q in hub.touching:
                if q.kind != kind or q in used or not q.alive or q.uid in reacted or not self._slot_ok(gp, head, q):
                    continue
                bodies[head] = q
                used.add(q)
                if self._fill(gp, group, bodies, used, reacted):
                    break
                used.discard(q)
                for s in group:
                    if bodies[s] is not None:
                        used.discard(bodies[s])
                        bodies[s] = None
            else:
                return None
        return bodies

    def _graph_combinations(self, gp: GraphPlan, hub: Particle) -> int:
        """How many choices of heads a rated graph rule has now (its rate is per combination)."""
        if self._match_graph(gp, hub, set()) is None:
            return 0
        total = 1
        for group in gp.complexes[1:]:
            kind = gp.slots[group[0]]
            total *= sum(1 for q in hub.touching if q.kind == kind and self._slot_ok(gp, group[0], q))
        return max(total, 1)

    def _react_graph(self, hub: Particle, reacted: set) -> None:
        """Fire the hub's graph rules that its contacts complete. A hub that a rule keeps as it is
        (``A + B -> A.B``) may go on to react with other partners in the same step, so two
        contacts that begin together both count; partners react once per step."""
        for _ in range(len(hub.touching) + 1):
            kind, version = hub.kind, hub.version
            for gp in self.plan.graph_hub_rules.get(hub.kind, ()):
                if gp.rate is not None:
                    continue
                bodies = self._match_graph(gp, hub, reacted)
                if bodies is not None:
                    reacted.update(p.uid for p in bodies[1:])
                    self._apply_graph(gp, bodies)
                    break
            else:
                return
            if not hub.alive or hub.version != version or hub.kind != kind:
                reacted.add(hub.uid)
                if hub.alive and hub.touching:
                    self._retry.append((hub, next(iter(hub.touching))))
                return

    def _apply_graph(self, gp: GraphPlan, bodies: list[Particle]) -> None:
        """Break the rule's bonds, destroy, convert (keeping other bonds if the rule writes bonds),
        create, then make the rule's bonds; momentum as in :meth:`_apply`."""
        tr = gp.transform
        for a, b in gp.breaks:
            if bodies[b] in bodies[a].bonds:
                self._unbond(bodies[a], bodies[b])
        refs = list(bodies) + self._transform(gp.index, tr, bodies, keep_bonds=gp.keep_bonds, thermal_start=False)
        for a, b, kind in gp.make:
            pa, pb = refs[a], refs[b]
            if pa.alive and pb.alive and pb not in pa.bonds:
                self._bond(pa, pb, spec_kind=kind)
        self.events[gp.index] += 1
        for p in refs:
            if p.alive and self._rate_armed:
                self._rearm(p)

    def _schedule_pair(self, a: Particle, b: Particle) -> None:
        """A bond a-b exists between kinds that some 'A.B -> ...' rule names: schedule its event.
        Without a rate it is due at once (at the end of this step, or of the next if it arose
        from a scheduled event); with rates, after an exponential wait at their sum."""
        plans = self.plan.pair_rules.get((min(a.kind, b.kind), max(a.kind, b.kind)))
        if not plans:
            return
        if any(g.rate is None for g in plans):
            when = self.t + (self.dt / 2 if self._firing else 0.0)
        else:
            when = self.t + self._waiting(sum(g.rate for g in plans))
        self._seq += 1
        heapq.heappush(self._schedule, (when, self._seq, PAIR_EVENT, a, a.version))
        self._pair_events[self._seq] = (b, b.version, a.bonds[b])

    def _fire_pair(self, seq: int, a: Particle, version: int) -> None:
        b, b_version, bond = self._pair_events.pop(seq)
        if not (a.alive and b.alive and a.version == version and b.version == b_version and a.bonds.get(b) is bond):
            return  # the bond broke, or an end changed type (which scheduled a fresh event)
        plans = self.plan.pair_rules[(min(a.kind, b.kind), max(a.kind, b.kind))]
        at_once = [g for g in plans if g.rate is None]
        if at_once:
            gp = at_once[0]
        else:
            gp, u = plans[0], self.rng.random() * sum(g.rate for g in plans)
            for gp in plans:
                u -= gp.rate
                if u < 0:
                    break
        if gp.slots[0] == gp.slots[1]:
            bodies = [a, b] if self.rng.random() < 0.5 else [b, a]
        else:
            bodies = [a, b] if a.kind == gp.slots[0] else [b, a]
        if all(self._slot_ok(gp, s, p) for s, p in enumerate(bodies)):
            self._apply_graph(gp, bodies)
        if a.bonds.get(b) is bond and a.version == version and b.version == b_version and not at_once:
            self._schedule_pair(a, b)  # the pair is as it was: its clock starts again (memoryless)

    def _react_contacts(self) -> None:
        """Fire the contact rules that the contacts begun this step made possible."""
        reacted: set[int] = set()
        plan = self.plan
        while self._candidates:
            batch_, self._candidates = self._candidates, []
            for a, b in batch_:
                if not (a.alive and b.alive) or b not in a.touching:
                    continue
                if a.kind == b.kind and a.kind in plan.bond_rules:
                    bp = plan.bond_rules[a.kind]
                    if bp.rate is None:
                        if a.uid not in reacted and b.uid not in reacted:
                            self._try_bond(bp, a, b)
                    else:
                        self._rearm(a)
                        self._rearm(b)
                for hub in (a, b):
                    if hub.uid in reacted or not hub.alive:
                        continue
                    if hub.kind in self._rated_hubs:
                        self._rearm(hub)  # a new contact changes the rate of its rated rules
                    for cp in plan.hub_rules.get(hub.kind, ()):
                        if cp.rate is not None:
                            continue
                        bodies = self._match(cp, hub, reacted)
                        if bodies is not None:
                            for p in bodies:
                                reacted.add(p.uid)
                            self._apply(cp.index, cp.transform, bodies)
                            # The hub may still touch enough partners to fire again: next step.
                            if hub.alive and hub.touching:
                                self._retry.append((hub, next(iter(hub.touching))))
                            break
                    if plan.graph_hub_rules and hub.uid not in reacted and hub.alive:
                        self._react_graph(hub, reacted)

    def _push(self, when: float, tag: int, p: Particle) -> None:
        self._seq += 1
        heapq.heappush(self._schedule, (when, self._seq, tag, p, p.version))

    def _waiting(self, rate: float) -> float:
        """An exponential waiting time of the given rate, from draws made in bulk."""
        i = self._exp_next
        if i >= len(self._exp_pool):
            self._exp_pool = self.rng.standard_exponential(EXP_POOL).tolist()
            i = 0
        self._exp_next = i + 1
        return self._exp_pool[i] / rate

    def _schedule_spontaneous(self, p: Particle) -> None:
        total = self._spont_total.get(p.kind)
        if total:  # (_push and _waiting, inlined: every spontaneous firing and new body comes here)
            i = self._exp_next
            if i >= len(self._exp_pool):
                self._exp_pool = self.rng.standard_exponential(EXP_POOL).tolist()
                i = 0
            self._exp_next = i + 1
            self._seq += 1
            heapq.heappush(self._schedule, (self.t + self._exp_pool[i] / total, self._seq, -1, p, p.version))

    def _arm(self, cp: ContactPlan, hub: Particle) -> None:
        """A rate contact rule: schedule its next firing while the hub's contacts allow it."""
        key = (hub.uid, cp.index)
        if key in self._rate_armed:
            return
        combos = self._graph_combinations(cp, hub) if isinstance(cp, GraphPlan) else self._combinations(cp, hub)
        if combos:
            self._push(self.t + self._waiting(cp.rate * combos), cp.index, hub)
            self._rate_armed[key] = self._seq  # only this entry of the schedule may fire
            self._armed_by_uid.setdefault(hub.uid, []).append(cp.index)

    def _bond_partners(self, bp: BondPlan, a: Particle) -> list[Particle]:
        return [q for q in a.touching if q.kind == bp.kind and q not in a.bonds]

    def _arm_bond(self, bp: BondPlan, a: Particle) -> None:
        """A bonding rule with a rate fires at that rate per touching pair: each end of a
        pair carries half of it, spread over its eligible partners."""
        key = (a.uid, bp.index)
        if key in self._rate_armed:
            return
        n = len(self._bond_partners(bp, a))
        if n:
            self._push(self.t + self._waiting(bp.rate * n / 2), bp.index, a)
            self._rate_armed[key] = self._seq
            self._armed_by_uid.setdefault(a.uid, []).append(bp.index)

    def _rearm(self, p: Particle) -> None:
        """Contacts or bonds of p changed: redraw its rated rules' waiting times (memoryless)."""
        self._disarm(p)
        if not p.alive:
            return
        for cp in self.plan.hub_rules.get(p.kind, ()):
            if cp.rate is not None:
                self._arm(cp, p)
        for gp in self.plan.graph_hub_rules.get(p.kind, ()):
            if gp.rate is not None:
                self._arm(gp, p)
        bp = self.plan.bond_rules.get(p.kind)
        if bp is not None and bp.rate is not None:
            self._arm_bond(bp, p)

    def _disarm(self, p: Particle) -> None:
        for index in self._armed_by_uid.pop(p.uid, ()):
            self._rate_armed.pop((p.uid, index), None)

    @staticmethod
    def _combinations(cp: ContactPlan, hub: Particle) -> int:
        total = 1
        for kind, need in cp.partners:
            have = sum(1 for q in hub.touching if q.kind == kind)
            total *= math.comb(have, need)
        return total

    def _fire_due(self) -> None:
        self._firing = True
        try:
            self._fire_due_events()
        finally:
            self._firing = False

    def _fire_due_events(self) -> None:
        rules = self.model.rules
        while self._schedule and self._schedule[0][0] <= self.t:
            when, seq, tag, p, version = heapq.heappop(self._schedule)
            if tag == PAIR_EVENT:
                self._fire_pair(seq, p, version)
                continue
            if not p.alive or p.version != version:
                continue
            if tag < 0:  # spontaneous: pick one of the kind's rules in proportion to its rate
                plans = self.plan.spontaneous_by_kind[p.kind]
                sp = plans[0]
                if len(plans) > 1:
                    u = self.rng.random() * self._spont_total[p.kind]
                    for sp in plans:
                        u -= sp.rate
                        if u < 0:
                            break
                region = sp.rule.region
                if region is not None and not region.contains(*self._position(p)):
                    # Thinning: the body's clock ticks at the full rate and a tick outside does nothing,
                    # so the rule's rate is exactly RATE while the body is inside, 0 outside.
                    self._schedule_spontaneous(p)
                    continue
                self._apply(sp.index, sp.transform, [p])
                if p.alive and p.version == version:  # kept unchanged (X -> 2X): its clock runs on
                    self._schedule_spontaneous(p)
                continue
            key = (p.uid, tag)
            if self._rate_armed.get(key) != seq:  # disarmed or redrawn since: a stale entry
                continue
            del self._rate_armed[key]
            armed = self._armed_by_uid.get(p.uid)
            if armed and tag in armed:
                armed.remove(tag)
            plan = self._plan_by_index[tag]
            if isinstance(plan, GraphPlan):
                bodies = self._match_graph(plan, p, set())
                if bodies is not None:
                    self._apply_graph(plan, bodies)
                if p.alive:
                    self._arm(plan, p)
                continue
            if rules[tag].is_bonding:
                partners = self._bond_partners(plan, p)
                if partners:
                    q = partners[int(self.rng.integers(len(partners)))]
                    if self._try_bond(plan, p, q):
                        self._rearm(q)
                self._rearm(p)  # the pair's contact lasts: it keeps its chance at the rate
                continue
            bodies = self._match(plan, p, set())
            if bodies is not None:
                self._apply(plan.index, plan.transform, bodies)
            self._arm(plan, p)  # contacts that last keep firing at the rate

    def _index_plan(self) -> None:
        """The look-ups built from the plan: the same at the start and after a change of rates."""
        plan = self.plan
        self._plan_by_index = {p.index: p for p in (*plan.contact, *plan.bonds, *plan.graph)}
        self._rated_hubs = {p.hub for p in plan.contact if p.rate is not None}
        self._rated_hubs |= {p.hub for p in plan.graph if p.rate is not None and not p.on_bond}
        self._spont_total = {k: sum(p.rate for p in ps) for k, ps in plan.spontaneous_by_kind.items()}
