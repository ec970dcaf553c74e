"""A real glTF client for the tests: Debian's three.js (libjs-three, r111: three.min.js and
examples/js/loaders/GLTFLoader.js) in Debian's headless Chromium, with WebGL on its software
path (SwiftShader through ANGLE; `--use-gl=swiftshader` gives no WebGL in Chromium 156). The
page parses .glb files embedded in it, renders one frame of each from a camera the test gives,
in a canvas of its own, and Chromium saves one screenshot of them all (one browser start for
many pictures). Every run is bounded: past its time the browser's whole process
group is killed."""
from __future__ import annotations

import base64
import json
import os
import shutil
import signal
import subprocess
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

THREE = Path("/usr/share/javascript/three")
SCRIPTS = (THREE / "three.min.js", THREE / "examples/js/loaders/GLTFLoader.js")
BROWSERS = ("chromium", "chromium-browser")
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--disable-sync", "--no-first-run",
         "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--enable-logging=stderr",
         "--v=0", "--hide-scrollbars")
SECONDS = 90         # a run of one page, start to screenshot
VIRTUAL_MS = 10_000  # page time Chromium lets pass (parsing, image decoding) before the shot
BACKGROUND = (255, 0, 255)   # magenta: never a grey AO value


def browser() -> str | None:
    """The Chromium executable on PATH, or None."""
    return next((found for name in BROWSERS if (found := shutil.which(name))), None)


def missing() -> str | None:
    """Why no real glTF client can run here, or None when one can."""
    if browser() is None:
        return "no chromium on PATH (Debian's chromium; .ci/setup installs it as root)"
    absent = [str(path) for path in SCRIPTS if not path.is_file()]
    if absent:
        return f"no three.js: {', '.join(absent)} missing (Debian's libjs-three)"
    return None


def scene(glb: bytes, *, eye, target, up, fovy: float, size: tuple[int, int],
          ambient: float = 0.0, directional: float = 0.0) -> dict:
    """One picture for `page`: `glb` shown with THREE.GLTFLoader by a perspective camera at
    `eye` looking at `target` with image-up `up`, vertical field of view `fovy` radians, `size`
    (W, H) pixels, under an ambient (indirect) and a headlight directional (direct) light of the
    given intensities, linear output."""
    width, height = size
    return dict(glb=base64.b64encode(glb).decode(), eye=list(map(float, eye)),
                target=list(map(float, target)), up=list(map(float, up)),
                fovy=float(np.degrees(fovy)), width=width, height=height, ambient=ambient,
                directional=directional)


def page(scenes: list[dict]) -> str:
    """The HTML of a page that shows each of `scenes` in a canvas of its own, one below the
    other, each with its own renderer, camera and lights (nothing shared between them). When
    every one has rendered it logs "vbao: rendered [{...}, ...]" (what each loader made of the
    material), or "vbao: error ..."."""
    scripts = "\n".join(f'<script src="{path.as_uri()}"></script>' for path in SCRIPTS)
    return f"""<!doctype html><html><head><meta charset="utf-8">
<style>html, body {{ margin: 0; padding: 0; overflow: hidden;
  background: rgb{BACKGROUND}; }} canvas {{ display: block; }}</style>
{scripts}</head><body><script>
var scenes = {json.dumps(scenes)};
var found = new Array(scenes.length), left = scenes.length;
function show(setup, index) {{
  var glb = Uint8Array.from(atob(setup.glb), c => c.charCodeAt(0));
  var renderer = new THREE.WebGLRenderer({{preserveDrawingBuffer: true, antialias: false}});
  renderer.setPixelRatio(1);
  renderer.setSize(setup.width, setup.height);
  renderer.setClearColor(new THREE.Color(0.5, 0.5, 0.5));
  document.body.appendChild(renderer.domElement);
  var reach = new THREE.Vector3().fromArray(setup.eye).distanceTo(
    new THREE.Vector3().fromArray(setup.target));
  var camera = new THREE.PerspectiveCamera(setup.fovy, setup.width / setup.height,
                                           0.01 * reach, 10 * reach);
  camera.position.fromArray(setup.eye);
  camera.up.fromArray(setup.up);
  camera.lookAt(new THREE.Vector3().fromArray(setup.target));
  var scene = new THREE.Scene();
  if (setup.ambient > 0) scene.add(new THREE.AmbientLight(0xffffff, setup.ambient));
  if (setup.directional > 0) {{
    var light = new THREE.DirectionalLight(0xffffff, setup.directional);
    light.position.fromArray(setup.eye);
    light.target.position.fromArray(setup.target);
    scene.add(light, light.target);
  }}
  new THREE.GLTFLoader().parse(glb.buffer, "", function (gltf) {{
    scene.add(gltf.scene);
    found[index] = {{}};
    gltf.scene.traverse(function (node) {{
      if (node.isMesh) found[index] = {{aoMap: !!node.material.aoMap, map: !!node.material.map,
        vertexColors: node.material.vertexColors, uv2: !!node.geometry.attributes.uv2,
        uv: !!node.geometry.attributes.uv, material: node.material.type}};
    }});
    renderer.render(scene, camera);
    if (--left == 0) console.log("vbao: rendered " + JSON.stringify(found));
  }}, function (error) {{ console.log("vbao: error " + error); }});
}}
try {{ scenes.forEach(show); }} catch (error) {{ console.log("vbao: error " + error); }}
</script></body></html>"""


class BrowserFailed(RuntimeError):
    """Chromium ended without a screenshot, or the page logged an error."""


def screenshots(scenes: list[dict], seconds: float = SECONDS) -> list[tuple[np.ndarray, dict]]:
    """Per scene (see `scene`), RGB (H, W, 3) uint8 of its canvas in Chromium's screenshot of
    `page(scenes)`, and what the page logged for it after "vbao: rendered" (a dict);
    BrowserFailed otherwise. One browser run for all of them, in a fresh profile; its process
    group is killed past `seconds`."""
    size = (max(setup["width"] for setup in scenes), sum(setup["height"] for setup in scenes))
    html = page(scenes)
    with tempfile.TemporaryDirectory(prefix="vbao-browser-") as private:
        folder = Path(private)
        (folder / "page.html").write_text(html)
        shot = folder / "shot.png"
        command = [browser(), *FLAGS, f"--user-data-dir={folder / 'profile'}",
                   f"--window-size={size[0]},{size[1]}", f"--virtual-time-budget={VIRTUAL_MS}",
                   f"--screenshot={shot}", (folder / "page.html").as_uri()]
        process = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                   stderr=subprocess.PIPE, text=True, start_new_session=True,
                                   cwd=folder)
        try:
            _, log = process.communicate(timeout=seconds)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
            raise BrowserFailed(f"chromium did not finish within {seconds} s") from None
        finally:
            if process.poll() is None:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
        said = [line.split('"vbao: ', 1)[1].rsplit('"', 1)[0] for line in log.splitlines()
                if '"vbao: ' in line]
        if not said or not said[-1].startswith("rendered ") or not shot.is_file():
            tail = " | ".join(log.strip().splitlines()[-5:])
            raise BrowserFailed(f"no rendered page (exit {process.returncode}): "
                                f"{said or tail}")
        with Image.open(shot) as image:
            picture = np.asarray(image.convert("RGB"))
        if picture.shape[:2] != (size[1], size[0]):
            raise BrowserFailed(f"a screenshot of {picture.shape[1]}x{picture.shape[0]} pixels, "
                                f"not {size[0]}x{size[1]}")
        tops = np.cumsum([0] + [setup["height"] for setup in scenes])
        return [(picture[top:top + setup["height"], :setup["width"]], found) for top, setup, found
                in zip(tops, scenes, json.loads(said[-1][len("rendered "):]))]
