"""Prometheus text metrics of what the monitor has seen (python3-prometheus-client).

cutbox_box_state{state}             1 for the box's current state, 0 for the others
cutbox_box_mode{mode}               likewise for the mode
cutbox_box_cycle                    the box's cycle counter of its last status
cutbox_faults_total{fault}          faults the monitor saw latch (by code)
cutbox_events_total{kind}           events of the session (state, fault, refusal, reset, node, event)
cutbox_frames_total{node,result}    frames read, by sending node and verdict (good, bad_crc,
                                    bad_length, stale, unknown)
cutbox_input_age_seconds{node}      histogram of the box's input ages (BOX_STATUS MasterAge/SlaveAge)
cutbox_missed_deadlines_total       the box's own missed-deadline counter
cutbox_e2e_bad_total                the box's count of bad frames (all nodes)
cutbox_auth_bad_total{link}         the box's MAC failures per link (BOX_STATUS page 1)
cutbox_rx_dropped_total             frames the box dropped beyond a drain budget
cutbox_node_absent{node}            1 while the box reports the node absent
cutbox_bus_load_ratio{iface}        worst-case wire time of the frames seen / elapsed time
cutbox_trace_on                     1 while BOX_TRACE frames arrive
cutbox_monitor_frame_age_seconds    now - the newest frame's time (a stalled source shows)
"""

from __future__ import annotations

import time

from prometheus_client.core import CollectorRegistry, CounterMetricFamily, GaugeMetricFamily, \
    HistogramMetricFamily
from prometheus_client.exposition import generate_latest

from . import model


class _Collector:
    def __init__(self, mon: model.Monitor):
        self.mon = mon

    def collect(self):
        mon = self.mon
        with mon.lock:
            snap = mon._snapshot()  # noqa: SLF001 (under the lock)
            frames = dict(mon.frames)
            faults = dict(mon.faults)
            kinds = {}
            for e in mon.events:
                kinds[e["kind"]] = kinds.get(e["kind"], 0) + 1
            hist = {n: list(h) for n, h in mon.age_hist.items()}
            sums = dict(mon.age_sum)
        g = GaugeMetricFamily("cutbox_box_state", "1 for the box's current state (BOX_STATUS)", labels=["state"])
        for s in model.STATES.values():
            g.add_metric([s], 1.0 if snap.get("state") == s else 0.0)
        yield g
        g = GaugeMetricFamily("cutbox_box_mode", "1 for the box's current mode", labels=["mode"])
        for m in mon.names.get("Mode", {}).values():
            g.add_metric([m], 1.0 if snap.get("mode") == m else 0.0)
        yield g
        if "cycle" in snap:
            yield GaugeMetricFamily("cutbox_box_cycle", "the box's cycle of its last status", value=snap["cycle"])
            yield CounterMetricFamily("cutbox_missed_deadlines", "the box's missed deadlines",
                                      value=snap["missed_deadlines"])
            yield CounterMetricFamily("cutbox_e2e_bad", "the box's bad frames, all nodes", value=snap["e2e_bad_total"])
            yield CounterMetricFamily("cutbox_rx_dropped", "frames the box dropped beyond a drain budget",
                                      value=snap["rx_dropped"])
            g = GaugeMetricFamily("cutbox_node_absent", "1 while the box reports the node absent", labels=["node"])
            for n, d in snap["nodes"].items():
                g.add_metric([n], 1.0 if d["absent"] else 0.0)
            yield g
        if "auth_bad" in snap:
            c = CounterMetricFamily("cutbox_auth_bad", "MAC failures the box counted per link", labels=["link"])
            for link, n in snap["auth_bad"].items():
                c.add_metric([link], n)
            yield c
        c = CounterMetricFamily("cutbox_faults", "faults seen latching, by code", labels=["fault"])
        for f, n in sorted(faults.items()):
            c.add_metric([f], n)
        yield c
        c = CounterMetricFamily("cutbox_events", "events of the session, by kind", labels=["kind"])
        for k, n in sorted(kinds.items()):
            c.add_metric([k], n)
        yield c
        c = CounterMetricFamily("cutbox_frames", "frames read, by sending node and verdict", labels=["node", "result"])
        for (node, result), n in sorted(frames.items()):
            c.add_metric([node, result], n)
        yield c
        h = HistogramMetricFamily("cutbox_input_age_seconds", "the box's input ages (BOX_STATUS)", labels=["node"])
        for node, counts in hist.items():
            cum, buckets = 0, []
            for bound, n in zip(list(model.AGE_BUCKETS) + [float("inf")], counts):
                cum += n
                buckets.append(("+Inf" if bound == float("inf") else repr(bound), cum))
            h.add_metric([node], buckets, sums[node])
        yield h
        g = GaugeMetricFamily("cutbox_bus_load_ratio", "worst-case wire time of the frames seen / elapsed",
                              labels=["iface"])
        for iface, load in sorted(snap["bus_load"].items()):
            if load is not None:
                g.add_metric([iface], load)
        yield g
        yield GaugeMetricFamily("cutbox_trace_on", "1 while BOX_TRACE frames arrive",
                                value=1 if snap["trace_on"] else 0)
        if snap["newest_t"] is not None:
            yield GaugeMetricFamily("cutbox_monitor_frame_age_seconds", "now - the newest frame's time",
                                    value=max(0.0, time.time() - snap["newest_t"]))


def registry(mon: model.Monitor) -> CollectorRegistry:
    r = CollectorRegistry(auto_describe=False)
    r.register(_Collector(mon))
    return r


def text(reg: CollectorRegistry) -> bytes:
    return generate_latest(reg)
