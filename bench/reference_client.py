#!/usr/bin/python3
"""reference_client.py — the Python reference client of issue #11 (PyAV + PIL + threads).

Does for a LeRobot v2.x/v3.0 dataset with mp4 videos what `demian annotate --backend openai
--strategy episode` does per call, the straightforward way, so the two can be compared on CPU:
one segment per episode, N frames at the centres of N equal bins (video::UniformIndices),
decoded with PyAV, JPEG-encoded with PIL (quality 90), base64 data URLs, the same request body
(system text, frames intro, frames, context block, aspect instruction last, strict json_schema),
POSTed from a thread pool (http.client, one keep-alive connection per thread), replies parsed
and validated (the field is a non-empty string of at most K sentences). No store is written.

Prints one JSON line: calls, ok, wall_s, cpu_s (user+sys of this process, from os.times()).

Usage: /usr/bin/python3 bench/reference_client.py DATASET --endpoint http://127.0.0.1:PORT/v1
         [--camera KEY] [--frames 10] [--concurrency 64] [--prompts prompts/robot]
Needs python3-av and python3-pil (Debian); bench-only, not bootstrap packages (docs/performance.md).
"""
import argparse, base64, concurrent.futures as cf, http.client, io, json, os, re, threading, time
from urllib.parse import urlparse

import av
from PIL import Image

ASPECTS = ["physical_motion", "scene_composition", "arm_pose", "reasoning"]


def uniform_indices(lo, hi, n):
    out = []
    for k in range(n):
        i = lo + (2 * k + 1) * (hi - lo) // (2 * n)
        if not out or out[-1] != i:
            out.append(i)
    return out


def episodes(root):
    info = json.load(open(os.path.join(root, "meta", "info.json")))
    eps = []
    if os.path.exists(os.path.join(root, "meta", "episodes.jsonl")):  # v2.x
        for line in open(os.path.join(root, "meta", "episodes.jsonl")):
            e = json.loads(line)
            eps.append((e["episode_index"], e["length"], [t for t in e["tasks"]]))
    return info, eps


def video_path(root, info, ep, key):
    chunk = ep // info.get("chunks_size", 1000)
    rel = info["video_path"].format(episode_chunk=chunk, episode_index=ep, video_key=key)
    p = os.path.join(root, rel)
    if not os.path.exists(p):  # the chunk template may be wrong (gr00t); use the standard chunk
        p = os.path.join(root, "videos", "chunk-%03d" % chunk, key, "episode_%06d.mp4" % ep)
    return p


def frames_jpeg(path, wanted):
    want, out = set(wanted), []
    with av.open(path) as c:
        for i, frame in enumerate(c.decode(video=0)):
            if i in want:
                buf = io.BytesIO()
                frame.to_image().save(buf, format="JPEG", quality=90)
                out.append(buf.getvalue())
            if i >= wanted[-1]:
                break
    return out


def context(task, lo, hi, fps):
    return ("Context:\n- Task description: %s\n- This clip: segment 1 of 1, frames %d to %d (%.1f s)\n"
            "- Previous clip: none (this is the first)\n- Next clip: none (this is the last)\n"
            % (task, lo, hi, (hi - lo) / fps))


def body(model, system, urls, ctx, aspect, instruction, k):
    user = [{"type": "text", "text": "The following %d frames are sampled in temporal order from one clip." % len(urls)}]
    user += [{"type": "image_url", "image_url": {"url": u}} for u in urls]
    user.append({"type": "text", "text": ctx})
    user.append({"type": "text", "text": instruction + '\n\nAnswer with only the JSON object {"%s": "..."}, '
                 "each value at most %d sentences." % (aspect, k)})
    schema = {"type": "object", "properties": {aspect: {"type": "string"}}, "required": [aspect],
              "additionalProperties": False}
    return json.dumps({"model": model, "messages": [{"role": "system", "content": system},
                                                    {"role": "user", "content": user}],
                       "max_tokens": 256, "temperature": 0.2,
                       "response_format": {"type": "json_schema", "json_schema": {
                           "name": "demian_" + aspect, "strict": True, "schema": schema}}})


SENTENCE_END = re.compile(r"(?<!e\.g)(?<!i\.e)[.!?]+[\"')\]]*(\s|$)")


def valid(content, aspect, k):
    text = content.strip()
    if text.startswith("```"):
        text = text.strip("`").removeprefix("json").strip()
    try:
        obj = json.loads(text)
    except ValueError:
        return False
    v = obj.get(aspect) if isinstance(obj, dict) else None
    if not isinstance(v, str) or not v.strip():
        return False
    return max(1, len(SENTENCE_END.findall(v.strip()))) <= k


local = threading.local()


def post(url, payload):
    if not hasattr(local, "conn"):
        local.conn = http.client.HTTPConnection(url.hostname, url.port, timeout=120)
    local.conn.request("POST", url.path.rstrip("/") + "/chat/completions", payload,
                       {"Content-Type": "application/json"})
    r = local.conn.getresponse()
    data = r.read()
    return r.status, data


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dataset")
    ap.add_argument("--endpoint", required=True)
    ap.add_argument("--model", default="bench")
    ap.add_argument("--camera", default="")
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--concurrency", type=int, default=64)
    ap.add_argument("--max-sentences", type=int, default=2)
    ap.add_argument("--prompts", default=os.path.join(os.path.dirname(__file__), "..", "prompts", "robot"))
    a = ap.parse_args()
    t0, c0 = time.monotonic(), os.times()
    info, eps = episodes(a.dataset)
    cams = [k for k, f in info["features"].items() if f.get("dtype") == "video"]
    system = open(os.path.join(a.prompts, "system.txt")).read().strip().replace("{max_sentences}", str(a.max_sentences))
    instr = {x: open(os.path.join(a.prompts, x + ".txt")).read().strip() for x in ASPECTS}
    url = urlparse(a.endpoint)
    jobs = []
    for ep, length, tasks in eps:
        paths = [video_path(a.dataset, info, ep, c) for c in ([a.camera] if a.camera else cams)]
        path = next((p for p in paths if os.path.exists(p)), None)
        if path is None:
            continue
        jpegs = frames_jpeg(path, uniform_indices(0, length, a.frames))
        urls = ["data:image/jpeg;base64," + base64.b64encode(j).decode() for j in jpegs]
        ctx = context(tasks[0] if tasks else "", 0, length, info["fps"])
        for x in ASPECTS:
            jobs.append((x, body(a.model, system, urls, ctx, x, instr[x], a.max_sentences)))

    def call(job):
        aspect, payload = job
        status, data = post(url, payload)
        if status != 200:
            return False
        reply = json.loads(data)
        return valid(reply["choices"][0]["message"]["content"], aspect, a.max_sentences)

    with cf.ThreadPoolExecutor(max_workers=a.concurrency) as pool:
        ok = sum(pool.map(call, jobs))
    c1 = os.times()
    print(json.dumps({"calls": len(jobs), "ok": ok, "wall_s": time.monotonic() - t0,
                      "cpu_s": (c1.user - c0.user) + (c1.system - c0.system)}))


if __name__ == "__main__":
    main()
