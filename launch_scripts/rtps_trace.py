#!/usr/bin/env python3
"""Summarise the RTPS traffic in a pcap (`tcpdump -i lo`, e.g. the pcaps `discovery_check.py --capture DIR` keeps
of missed starts), with no dissector installed: the participants announced (GUID prefix, first seen, metatraffic
locator), the writers of a topic (from SEDP publications), and with `--pair A B` every DATA / HEARTBEAT / ACKNACK /
GAP between two participants in time order (SPDP, SEDP with topic names, user endpoints by entity id).

  python3 launch_scripts/rtps_trace.py /tmp/disc/start-006.pcap --topic rt/shoulder/actuator_commands
  python3 launch_scripts/rtps_trace.py /tmp/disc/start-006.pcap --pair 01129ae1 010f78fdc95f

GUID prefixes may be abbreviated to any unique start. RustDDS participants' prefixes start with 0112, Fast DDS's
(rclpy) with 010f.
"""
import struct
import sys
import argparse
from collections import defaultdict

SUB = {0x15: "DATA", 0x16: "DATA_FRAG", 0x07: "HB", 0x06: "ACKNACK", 0x0e: "INFO_DST", 0x09: "INFO_TS", 0x08: "GAP",
       0x0c: "INFO_SRC", 0x13: "HB_FRAG", 0x12: "NACK_FRAG", 0x01: "PAD", 0x0d: "INFO_REPLY"}
EID = {0x000100c2: "spdp_w", 0x000100c7: "spdp_r", 0x000003c2: "pub_w", 0x000003c7: "pub_r", 0x000004c2: "sub_w",
       0x000004c7: "sub_r", 0x000200c2: "pm_w", 0x000200c7: "pm_r", 0x000002c2: "topic_w", 0x000002c7: "topic_r",
       0: "unknown"}


def pcap_packets(path):
    with open(path, "rb") as f:
        gh = f.read(24)
        magic = struct.unpack("<I", gh[:4])[0]
        end = "<" if magic in (0xa1b2c3d4, 0xa1b23c4d) else ">"
        nsec = magic == 0xa1b23c4d
        link = struct.unpack(end + "I", gh[20:24])[0]
        while True:
            h = f.read(16)
            if len(h) < 16:
                return
            ts, tf, incl, orig = struct.unpack(end + "IIII", h)
            data = f.read(incl)
            t = ts + tf * (1e-9 if nsec else 1e-6)
            if link == 1:
                eth = data[14:]
                if struct.unpack(">H", data[12:14])[0] != 0x0800:
                    continue
            elif link == 113:  # linux cooked
                eth = data[16:]
            elif link == 276:  # linux cooked v2
                eth = data[20:]
            else:
                eth = data
            ihl = (eth[0] & 15) * 4
            if eth[9] != 17:
                continue
            src = ".".join(map(str, eth[12:16]))
            dst = ".".join(map(str, eth[16:20]))
            sport, dport = struct.unpack(">HH", eth[ihl:ihl + 4])
            yield t, src, sport, dst, dport, eth[ihl + 8:]


def plist(buf, le):
    e = "<" if le else ">"
    out = []
    i = 0
    while i + 4 <= len(buf):
        pid, ln = struct.unpack(e + "HH", buf[i:i + 4])
        if pid == 1:
            break
        out.append((pid, buf[i + 4:i + 4 + ln]))
        i += 4 + ln
    return out


def cdr_string(b, le):
    n = struct.unpack(("<" if le else ">") + "I", b[:4])[0]
    return b[4:4 + n].rstrip(b"\0").decode(errors="replace")


def parse(payload):
    if payload[:4] != b"RTPS":
        return None
    prefix = payload[8:20].hex()
    i = 20
    dst = None
    subs = []
    while i + 4 <= len(payload):
        sid, fl = payload[i], payload[i + 1]
        le = bool(fl & 1)
        e = "<" if le else ">"
        ln = struct.unpack(e + "H", payload[i + 2:i + 4])[0]
        body = payload[i + 4:i + 4 + ln] if ln else payload[i + 4:]
        name = SUB.get(sid, hex(sid))
        if sid == 0x0e:
            dst = body[:12].hex()
        elif sid in (0x15, 0x07, 0x06, 0x08):
            if sid == 0x15:
                rid, wid = struct.unpack(">II", body[4:12])
                hi, lo = struct.unpack(e + "iI", body[12:20])
                sn = (hi << 32) | lo
                oq = struct.unpack(e + "H", body[2:4])[0]
                p = 4 + oq
                ser = body[p:]
                info = {"sn": sn}
                if fl & 2:  # skip the inline QoS
                    j = 0
                    while j + 4 <= len(ser):
                        pid, l2 = struct.unpack(e + "HH", ser[j:j + 4])
                        j += 4 + l2
                        if pid == 1:
                            break
                    ser = ser[j:]
                if fl & 4 and len(ser) > 4:  # data
                    sle = ser[1] in (1, 3)
                    params = plist(ser[4:], sle)
                    for pid, v in params:
                        if pid == 0x0005:
                            info["topic"] = cdr_string(v, sle)
                        elif pid == 0x0050:
                            info["guid"] = v[:12].hex()
                        elif pid == 0x005a:
                            info["endpoint"] = v[:16].hex()
                        elif pid == 0x0032:
                            kind, port = struct.unpack(("<" if sle else ">") + "iI", v[:8])
                            info.setdefault("meta_uc", []).append(f"{'.'.join(map(str, v[20:24]))}:{port}")
                elif fl & 8:
                    info["dispose"] = True
                subs.append((name, dst, EID.get(rid, hex(rid)), EID.get(wid, hex(wid)), info))
            elif sid == 0x07:
                rid, wid = struct.unpack(">II", body[0:8])
                fh, fl_ = struct.unpack(e + "iI", body[8:16])
                lh, ll = struct.unpack(e + "iI", body[16:24])
                subs.append((name, dst, EID.get(rid, hex(rid)), EID.get(wid, hex(wid)),
                             {"first": (fh << 32) | fl_, "last": (lh << 32) | ll, "final": bool(fl & 2)}))
            elif sid == 0x06:
                rid, wid = struct.unpack(">II", body[0:8])
                bh, bl = struct.unpack(e + "iI", body[8:16])
                nbits = struct.unpack(e + "I", body[16:20])[0]
                subs.append((name, dst, EID.get(rid, hex(rid)), EID.get(wid, hex(wid)),
                             {"base": (bh << 32) | bl, "nbits": nbits}))
            elif sid == 0x08:
                rid, wid = struct.unpack(">II", body[0:8])
                subs.append((name, dst, EID.get(rid, hex(rid)), EID.get(wid, hex(wid)), {}))
        if ln == 0:
            break
        i += 4 + ln
    return prefix, subs


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("pcap")
    ap.add_argument("--topic", action="append", default=[])
    ap.add_argument("--pair", nargs=2, metavar=("A", "B"), help="guid prefixes (hex, any unique start)")
    ap.add_argument("--all", action="store_true", help="with --pair: also SPDP sent to other participants' ports")
    a = ap.parse_args()
    pk = list(pcap_packets(a.pcap))
    t0 = pk[0][0] if pk else 0
    port_owner = {}
    parts = {}
    writers = defaultdict(set)
    first_seen = {}
    rows = []
    for t, src, sp, dstip, dp, pl in pk:
        r = parse(pl)
        if not r:
            continue
        prefix, subs = r
        port_owner.setdefault(sp, set()).add(prefix)
        first_seen.setdefault(prefix, t - t0)
        for name, dst, rid, wid, info in subs:
            if name == "DATA" and wid == "spdp_w" and "guid" in info:
                parts[info["guid"]] = info.get("meta_uc")
            if name == "DATA" and wid == "pub_w" and "topic" in info:
                writers[info["topic"]].add(prefix)
            rows.append((t - t0, prefix, sp, dp, dst, name, rid, wid, info))
    print(f"{len(pk)} packets, {len(parts)} participants announced")
    for g, loc in parts.items():
        print(f"  {g} first {first_seen.get(g, -1):.3f} s meta {loc}")
    for tp in a.topic:
        print(f"writers of {tp}: {writers.get(tp)}")
    if a.pair:
        A = [p for p in parts if p.startswith(a.pair[0])]
        B = [p for p in parts if p.startswith(a.pair[1])]
        assert len(A) == 1 and len(B) == 1, (A, B)
        A, B = A[0], B[0]
        dport_of = defaultdict(set)
        for t, prefix, sp, dp, dst, name, rid, wid, info in rows:
            if prefix not in (A, B):
                continue
            other = B if prefix == A else A
            # to the other: INFO_DST other, or SPDP (no dst) to the other's metatraffic port
            if dst == other or (dst is None and name == "DATA" and wid == "spdp_w"):
                tag = "A->B" if prefix == A else "B->A"
                if dst is None:
                    # only show SPDP sent to the other's port
                    meta = parts.get(other) or []
                    ports = {int(m.split(":")[1]) for m in meta}
                    if dp not in ports and not a.all:
                        continue
                print(f"{t:8.3f} {tag} :{sp}->:{dp} {name} {wid}->{rid} {info}")


if __name__ == "__main__":
    main()
