"""The kernel cache is vbao's own: its PoCL builds live in its own folder under the XDG cache,
and only entries of PoCL's exact layout there are ever repaired. A folder the user names in
POCL_CACHE_DIR loses nothing, byte for byte: a damaged entry there is built past for the run
and named in one warning line. Nothing in a cache is opened that is not a regular file, and a
cache folder that cannot be used is named, with what to do."""
from __future__ import annotations

import os
import pwd
import shutil
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import PLATFORMS, USABLE
from planted import environment, vbao

ENTRY = "CDEFGHIJKLMNOPABCDEFGHIJKLMNOPABCDEFG"   # PoCL's layout: XX/ and 37 letters A-P


def snapshot(root: Path) -> dict[str, object]:
    """Every path under `root` (links not followed): a folder, a FIFO, a link's target or a
    file's bytes."""
    found: dict[str, object] = {}
    for folder, names, files in os.walk(root):
        for name in names + files:
            path = Path(folder, name)
            mode = path.lstat().st_mode
            found[str(path.relative_to(root))] = (
                "folder" if stat.S_ISDIR(mode) else "fifo" if stat.S_ISFIFO(mode)
                else ("link", os.readlink(path)) if stat.S_ISLNK(mode) else path.read_bytes())
    return found


ELF32 = b"\x7fELF\x01\x01\x01" + bytes(9) + b"\x03\x00\x03\x00" + bytes(32) + b"32-bit library"


def user_files(root: Path) -> None:
    """A folder of a user's own: a 32-bit shared object deep below it beside a keyring and a
    mail inbox, a GNU bc script with its README, a FIFO named program.bc, nested folders, and
    a link out of it."""
    files = {"share/.local/share/Steam/ubuntu12_32/steamclient.so": ELF32,
             "share/.local/share/keyrings/login.keyring": b"keyring \x00\x01 secrets",
             "share/.local/share/mail/inbox": b"From: a friend\n\nhello\n",
             "docs/math/pi.bc": b"scale = 50\n4 * a(1)\n",
             "docs/math/README": b"pi.bc: run with bc -l\n",
             "a/b/c/d/e/notes.txt": b"deep\n"}
    for name, data in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_bytes(data)
    (root / "queue" / "jobs").mkdir(parents=True)
    os.mkfifo(root / "queue" / "jobs" / "program.bc")
    (root / "docs" / "elsewhere").symlink_to(root / "share")


def survived(before: dict[str, object], root: Path) -> list[str]:
    """The paths of `before` that are gone or changed under `root`."""
    after = snapshot(root)
    return sorted(name for name, content in before.items() if after.get(name) != content)


@pytest.fixture
def mesh(work) -> Path:
    return work / "dragon.ply"


@pytest.mark.parametrize("device", PLATFORMS)
def test_a_users_folder_named_as_pocl_cache_dir_loses_nothing(device, tmp_path, mesh, warm):
    """`POCL_CACHE_DIR=$HOME vbao devices` deleted ~/.local/share whole (a 32-bit shared
    object below it), a folder holding a bc script, and hung on a FIFO named program.bc. Now
    every file of the user's survives, byte for byte, `vbao devices`, `--version` and a small
    `vbao ao`, with a scratch $HOME, and nothing hangs. Beside the user's files the folder
    holds PoCL's entries of the genuine kernels (a copy of the session's warm cache: no cold
    build), which PoCL may rewrite."""
    folder = tmp_path / "mine"
    user_files(folder)
    before = snapshot(folder)
    if device in warm:
        shutil.copytree(warm[device], folder, dirs_exist_ok=True)
    env = environment(POCL_CACHE_DIR=str(folder), HOME=str(tmp_path / "home"),
                      VBAO_DEVICE=device)
    out = mesh.parent / "out.ply"
    for args, code in ((["devices"], 0), (["--version"], 0),
                       (["ao", str(mesh), str(out), "--viewpoints", "12", "--resolution",
                         "64x48", "--quiet"], 0)):
        run = vbao(args, env, mesh.parent)
        assert run.returncode == code, run.stderr
        assert "warning" not in run.stderr
    assert out.is_file()
    assert survived(before, folder) == []


@pytest.fixture(scope="module")
def version_cache(tmp_path_factory, warm) -> Path:
    """vbao's cache folder (XDG_CACHE_HOME) as one `vbao --version` left it: the kernels built
    into vbao-mesh/pocl (there already, copied from the session's warm cache), the device's
    outcome in vbao-mesh/devices; to copy."""
    if not USABLE:
        pytest.skip("no OpenCL device builds kernels here")
    root = tmp_path_factory.mktemp("warm")
    shutil.copytree(warm[USABLE[0].values[0]], root / "xdg" / "vbao-mesh" / "pocl")
    run = vbao(["--version"], environment(XDG_CACHE_HOME=str(root / "xdg"),
                                          VBAO_DEVICE=USABLE[0].values[0]), root)
    assert run.returncode == 0 and "OpenCL device: " in run.stdout, run.stderr
    return root / "xdg"


DAMAGES = ("a FIFO", "a link", "cut short")


def damaged_entries(root: Path) -> list[Path]:
    """Entries of PoCL's layout under `root`, one per way of damage: their program.bc a FIFO,
    a link to a whole file, or cut short."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "whole.bc").write_bytes(b"BC\xc0\xde" + bytes(12))
    made = []
    for number, damage in enumerate(DAMAGES):
        entry = root / f"A{'BCD'[number]}" / ENTRY
        entry.mkdir(parents=True)
        if damage == "a FIFO":
            os.mkfifo(entry / "program.bc")
        elif damage == "a link":
            (entry / "program.bc").symlink_to(root / "whole.bc")
        else:
            (entry / "program.bc").write_bytes(b"BC\xc0\xde\x35\x14\x00\x00")
        made.append(entry)
    return made


def test_damaged_entries_in_the_users_folder_are_built_past_and_named_once(version_cache,
                                                                          tmp_path, mesh,
                                                                          usable_device):
    folder = tmp_path / "mine"
    shutil.copytree(version_cache / "vbao-mesh" / "pocl", folder)
    made = damaged_entries(folder)
    before = snapshot(folder)
    env = environment(POCL_CACHE_DIR=str(folder), XDG_CACHE_HOME=str(tmp_path / "xdg"),
                      VBAO_DEVICE=usable_device)
    shutil.copytree(version_cache / "vbao-mesh" / "devices",
                    tmp_path / "xdg" / "vbao-mesh" / "devices")
    run = vbao(["--version"], env, mesh.parent)
    assert run.returncode == 0 and "OpenCL device: " in run.stdout, run.stderr
    warning = run.stderr.splitlines()
    assert len(warning) == 1 and warning[0].startswith("vbao: warning: damaged "), run.stderr
    assert f"{made[0]} and 2 more in POCL_CACHE_DIR {folder}" in warning[0]
    assert survived(before, folder) == []


def test_damaged_entries_in_vbaos_own_folder_are_removed_and_nothing_else(version_cache,
                                                                          tmp_path, mesh,
                                                                          usable_device):
    own = tmp_path / "xdg" / "vbao-mesh" / "pocl"
    shutil.copytree(version_cache, tmp_path / "xdg")
    made = damaged_entries(own)
    user_files(own / "not-pocl")          # not of PoCL's layout: left alone
    (own / "AB" / "too-short").mkdir()
    old, fresh = own / "tempfile_aB3dE9.cl", own / "tempfile_Zz0Yy1"   # PoCL leaves these
    for path in (old, fresh, own / "tempfile_mine.txt"):
        path.write_text("int x;\n")
    os.utime(old, (1e9, 1e9))
    before = {name: content for name, content in snapshot(own).items()
              if not any(name.startswith(str(entry.relative_to(own))) for entry in made)
              and name != old.name}
    env = environment(XDG_CACHE_HOME=str(tmp_path / "xdg"), VBAO_DEVICE=usable_device)
    run = vbao(["--version"], env, mesh.parent)
    assert (run.returncode, run.stderr) == (0, "")
    assert not any(entry.exists() for entry in made) and not old.exists()
    assert survived(before, own) == []


def test_an_empty_pocl_cache_dir_or_no_home_uses_vbaos_own_folder(tmp_path, mesh):
    """PoCL aborts on POCL_CACHE_DIR="" (an assertion in pocl_cache.c, as PoCL starts) and,
    without HOME, caches in /tmp/pocl, which every user may write: vbao gives it its own
    folder, from XDG_CACHE_HOME (an absolute path, as the XDG rules ask) or the home of the
    password database."""
    show = ("import os\nfrom vbao_mesh.engine import opencl\nassert opencl.all_devices()\n"
            "print(os.environ['POCL_CACHE_DIR'])\n")
    home = Path(pwd.getpwuid(os.getuid()).pw_dir)
    for changes, folder in (
            ({"POCL_CACHE_DIR": "", "XDG_CACHE_HOME": str(tmp_path / "xdg")},
             tmp_path / "xdg" / "vbao-mesh" / "pocl"),
            ({"HOME": None}, home / ".cache" / "vbao-mesh" / "pocl"),
            ({"XDG_CACHE_HOME": "relative/cache", "HOME": str(tmp_path / "home")},
             tmp_path / "home" / ".cache" / "vbao-mesh" / "pocl")):
        run = subprocess.run([sys.executable, "-c", show], capture_output=True, text=True,
                             env=environment(**changes), cwd=mesh.parent, timeout=120)
        assert (run.returncode, run.stdout.strip()) == (0, str(folder)), run.stderr
    assert not (mesh.parent / "relative").exists()


def test_with_pocls_cache_off_no_entry_is_checked_or_touched(tmp_path, mesh):
    """POCL_KERNEL_CACHE=0 (anything but a leading 1, as PoCL reads it): PoCL reads no entry,
    so none is repaired, in vbao's folder or the user's, and none is named."""
    own = tmp_path / "xdg" / "vbao-mesh" / "pocl"
    damaged_entries(own)
    folder = tmp_path / "mine"
    damaged_entries(folder)
    before = snapshot(tmp_path)
    prepare = ("import os\nfrom vbao_mesh.engine import kernelcache\n"
               "print(kernelcache.prepare())\n")
    for cache in (None, str(folder)):
        env = environment(POCL_KERNEL_CACHE="0", POCL_CACHE_DIR=cache,
                          XDG_CACHE_HOME=str(tmp_path / "xdg"))
        run = subprocess.run([sys.executable, "-c", prepare], capture_output=True, text=True,
                             env=env, cwd=mesh.parent, timeout=120)
        assert (run.returncode, run.stderr) == (0, "") and "enabled=False" in run.stdout
    assert survived({name: content for name, content in before.items()
                     if name.startswith(("xdg", "mine"))}, tmp_path) == []


def read_only_mount_available(folder: Path) -> bool:
    probe = subprocess.run(["unshare", "-m", "sh", "-c",
                            f"mount --bind -o ro {folder} {folder}"], capture_output=True)
    return probe.returncode == 0


@pytest.mark.parametrize("where", ["XDG_CACHE_HOME=/dev/null", "POCL_CACHE_DIR a file",
                                   "read-only"])
def test_an_unusable_cache_folder_is_named_with_what_to_do_not_blamed_on_the_device(
        where, tmp_path, mesh):
    if where == "XDG_CACHE_HOME=/dev/null":
        env, named, advice = environment(XDG_CACHE_HOME="/dev/null"), \
            "/dev/null/vbao-mesh/pocl", "XDG_CACHE_HOME"
    elif where == "POCL_CACHE_DIR a file":
        (tmp_path / "a-file").write_text("mine\n")
        env, named, advice = environment(POCL_CACHE_DIR=str(tmp_path / "a-file")), \
            str(tmp_path / "a-file"), "POCL_CACHE_DIR"
    else:
        cache = tmp_path / "xdg"
        (cache / "vbao-mesh" / "pocl").mkdir(parents=True)
        if not read_only_mount_available(cache):
            pytest.skip("no mount namespace here for a read-only folder")
        env, named, advice = environment(XDG_CACHE_HOME=str(cache)), \
            str(cache / "vbao-mesh" / "pocl"), "read-only"
    for args in (["devices"], ["--version"]):
        command = [sys.executable, "-m", "vbao_mesh", *args]
        if where == "read-only":
            command = ["unshare", "-m", "sh", "-c",
                       f"mount --bind -o ro {tmp_path / 'xdg'} {tmp_path / 'xdg'} && exec "
                       + " ".join(command)]
        run = subprocess.run(command, capture_output=True, text=True, env=env, cwd=mesh.parent,
                             timeout=120)
        line = run.stderr if args == ["devices"] else run.stdout
        assert run.returncode == (2 if args == ["devices"] else 0), run.stderr
        assert len(line.splitlines()) == 1, line
        assert named in line and advice in line
        assert "self-test" not in line and "install" not in line
    if where == "POCL_CACHE_DIR a file":
        assert (tmp_path / "a-file").read_text() == "mine\n"
