"""``planner-service status`` as text: links, planner process and watchdog, track ages, last
cycles and upload counters."""

from __future__ import annotations

import time
from typing import Any


def status_text(s: dict[str, Any]) -> str:
    ident = s["identity"]
    lines = [
        f"planner-service {ident['sysid']}/{ident['compid']}, up {s['uptime_s']:.0f} s, "
        f"Δt {s['dt_s']:g} s (time scale {s['time_scale']:g}), {s['autopilot_flavour']}, "
        f"{s['cycles_run']} cycles, {s['overruns']} overruns, "
        f"{s.get('cut_short_cycles', 0)} cut short by the planning deadline, "
        f"loop max block {s['loop_max_block_ms']:.1f} ms "
        f"({s.get('loop_blocks_over_limit', 0)} over {s.get('loop_block_limit_ms', 20.0):g} ms), "
        f"{s.get('receive_overruns', 0)} datagrams dropped unread",
        "signing: "
        + (
            "off"
            if s.get("signing") is None
            else ("required" if s["signing"]["require"] else "on, unsigned accepted")
        ),
        "links:",
    ]
    for link in s["links"]:
        lines.append(
            f"  {link['url']} (port {link['local_port']}): in {link['messages_in']} msgs, "
            f"{link.get('bytes_in', 0)} bytes, {link['malformed']} malformed, "
            f"{link.get('receive_overruns', 0)} dropped unread (buffer "
            f"{link.get('receive_buffer', 0) // 1024} kB); out {link['datagrams_out']} "
            f"datagrams, {link['bytes_out']} bytes"
        )
        sig = link.get("signing")
        if sig is not None:
            lines.append(
                f"    signing: {sig['signed_ok']} ok, {sig['bad_signature']} bad signature, "
                f"{sig['replayed']} replayed, {sig['stale_stream']} stale, unsigned "
                f"{sig['unsigned_rejected']} rejected / {sig['unsigned_accepted']} accepted"
            )
    lines += _planner_lines(s)
    lines.append("tracks:")
    for t in s["tracks"]:
        age = "never heard" if t["age_s"] is None else f"{t['age_s']:.2f} s ({t['source']})"
        lines.append(f"  {t['id']:<8} {age}")
    if s["tracks_rejected"]:
        rejected = ", ".join(f"{k} {v}" for k, v in s["tracks_rejected"].items())
        lines.append(f"rejected reports: {rejected}")
    lines.append(f"done: {', '.join(s['done']) or '-'}")
    lines += _assignment_lines(s.get("assignment"))
    for uid, v in s.get("vehicles", {}).items():
        if v["operator"] is not None:
            lines.append(f"  {uid:<8} operator: {v['operator']} (not commanded, planned around)")
    enemy = s.get("enemy_tracks", {})
    if enemy.get("coasting") or enemy.get("lost"):
        lines.append(
            f"silent enemies: coasting {', '.join(enemy['coasting']) or '-'}; lost "
            f"{', '.join(enemy['lost']) or '-'}"
        )
    lines.append("last cycles:")
    for c in s["last_cycles"][-5:]:
        up = "-" if c["upload_ms"] is None else f"{c['upload_ms']:.1f}"
        cut = " (cut short)" if c.get("cut_short") else ""
        lines.append(
            f"  #{c['cycle']:<5} t={c['t_s']:7.1f}s plan {c['plan_ms']:6.1f} ms{cut}, "
            f"{c.get('subproblems', 1)} subproblems, upload {up} ms, "
            f"uploaded {c['uploaded']}/{c['planned']} (unchanged {c['unchanged']}, pending "
            f"{c['pending']}), retries {c['retries']}, {c['bytes_sent']} B"
        )
    lines.append("uploads:")
    for uid, u in s["uploads"].items():
        error = f", last error: {u['last_error']}" if u["last_error"] else ""
        lines.append(
            f"  {uid:<8} accepted {u['accepted']}, rejected {u['rejected']}, timeouts "
            f"{u['timeouts']}, superseded {u['superseded']}, unchanged {u['skipped_unchanged']}, "
            f"withheld {u.get('withheld', 0)}, retries {u['retries']}{error}"
        )
    lines += fence_lines(s.get("fences"))
    return "\n".join(lines)


def fence_lines(fences: dict[str, Any] | None) -> list[str]:
    """Each vehicle's geofence as the daemon last read it (fence_watch.py)."""
    if not fences:
        return []
    lines = ["geofences:"]
    for uid, f in fences.items():
        age = "never read" if f["age_s"] is None else f"read {f['age_s']:.0f} s ago"
        failed = f["timeouts"] + f["rejected"] + f["invalid"] + f["errors"]
        error = f", last error: {f['last_error']}" if f["last_error"] else ""
        held = " (not commanded until read)" if f["state"] == "unknown" else ""
        lines.append(
            f"  {uid:<8} {f['state']}{held}, {age}, reads {f['reads']}, changes {f['changes']}, "
            f"failures {failed} (timeouts {f['timeouts']}, rejected {f['rejected']}, invalid "
            f"{f['invalid']}), gave way to uploads {f.get('yielded', 0)}{error}"
        )
    return lines


def _assignment_lines(a: dict[str, Any] | None) -> list[str]:
    """Who hunts whom (``assignment: auto`` reassigns; pinned UAVs keep their named target)."""
    if a is None:
        return []
    bound = "" if a.get("bound_s") is None else f", bound {a['bound_s']:.1f} s"
    reason = "" if a.get("reason") is None else f", last solve: {a['reason']}"
    lines = [f"assignment: {a['mode']}{bound}{reason}"]
    pinned, committed = set(a.get("pinned", [])), set(a.get("committed", []))
    for uid, target in a["targets"].items():
        pin = " (pinned)" if uid in pinned and a["mode"] == "auto" else ""
        pin = " (committed: closing on it)" if uid in committed else pin
        lines.append(f"  {uid:<8} -> {target or '-'}{pin}")
    if a.get("struck_by"):
        lines.append("  struck: " + ", ".join(f"{e} by {u}" for e, u in a["struck_by"].items()))
    return lines


def _planner_lines(s: dict[str, Any]) -> list[str]:
    """The planning process and whether systemd's watchdog is fed (absent from older daemons)."""
    lines = []
    p = s.get("planner")
    if p is not None:
        if p["spare_pid"] is None:
            spare = "no spare"
        else:
            spare = f"spare {p['spare_pid']} {'ready' if p['spare_ready'] else 'starting'}"
        lines.append(
            f"planner process: pid {p['pid'] if p['pid'] is not None else '-'}, {p['state']}, "
            f"{spare}, deadline {p['cycle_timeout_s']:.3g} s; {p['restarts']} restarts "
            f"({p['timeouts']} timeouts, {p['crashes']} crashes, {p['restart_failures']} failed "
            f"to start), {p['errors']} planner errors, {p['skipped']} cycles skipped restarting"
        )
        r = p.get("last_restart")
        if r is not None:
            at = time.strftime("%H:%M:%S", time.localtime(r["at_unix"]))
            why = r["reason"]
            if r["waited_s"] is not None:
                why += f" after {r['waited_s']:.2f} s"
            if r["ready_after_s"] is not None:
                outcome = f"pid {r['new_pid']} ready in {r['ready_after_s']:.2f} s"
            elif r["failed"] is not None:
                outcome = f"pid {r['new_pid']} failed: {r['failed']}"
            else:
                outcome = f"pid {r['new_pid']} starting"
            cycle = "-" if r["cycle"] is None else r["cycle"]
            lines.append(
                f"  last restart: cycle {cycle}, {why}, at {at}; killed pid {r['old_pid']} "
                f"(exit {r['old_exitcode']}); {outcome}"
            )
    w = s.get("watchdog")
    if w is not None:
        age = "no cycle yet" if w["progress_age_s"] is None else f"{w['progress_age_s']:.1f} s"
        if not w["enabled"]:
            state = "off (no WATCHDOG_USEC)"
        else:
            state = "fed" if w["fed"] else "NOT FED (no cycle completes)"
        lines.append(
            f"watchdog: {state}; last progress {age} ago, bound {w['bound_s']:.1f} s, "
            f"{w['pings']} pings, starved {w['starved']} times"
        )
    return lines
