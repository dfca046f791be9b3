"""--push-to-hub through LeRobot's push path: a fake HfApi records the upload; offline, no network or
a refusing Hub give one sentence and leave the local dataset intact."""

from __future__ import annotations

import hashlib
import http.server
import threading
from pathlib import Path

import pytest
from huggingface_hub.utils import filter_repo_objects
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from levr_log.export import ExportRequest, export
from levr_log.export.hub import PushError, push_to_hub
from tests.fixtures.net import free_port

from .conftest import levr

REPO = "levr-test/hub"


@pytest.fixture(scope="module")
def dataset_root(quest_sessions, tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("hub") / "ds"
    export(ExportRequest(sessions=quest_sessions[:1], repo_id=REPO, root=root))
    return root


def _digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in root.rglob("*") if p.is_file()}


class FakeHub:
    """What the Hub would hold: repos, files (path → bytes), tags — fed by the same calls as HfApi."""

    def __init__(self) -> None:
        self.repos: dict[str, dict] = {}
        self.files: dict[str, bytes] = {}
        self.tags: set[str] = set()
        self.calls: list[str] = []
        hub = self

        class FakeHfApi:
            def __init__(self, *a, **kw) -> None:
                pass

            def create_repo(self, repo_id, *, repo_type=None, private=None, exist_ok=False, **kw):
                hub.calls.append("create_repo")
                if repo_id in hub.repos and not exist_ok:
                    raise RuntimeError("repo exists")
                hub.repos.setdefault(repo_id, {"type": repo_type, "private": private})
                return f"https://huggingface.co/datasets/{repo_id}"

            def upload_folder(self, *, repo_id, folder_path, repo_type=None, revision=None, allow_patterns=None,
                              ignore_patterns=None, **kw):
                hub.calls.append("upload_folder")
                assert repo_id in hub.repos and repo_type == "dataset"
                root = Path(folder_path)
                rel = sorted(str(p.relative_to(root)) for p in root.rglob("*") if p.is_file())
                for r in filter_repo_objects(rel, allow_patterns=allow_patterns, ignore_patterns=ignore_patterns):
                    hub.files[r] = (root / r).read_bytes()

            def upload_large_folder(self, **kw):
                return self.upload_folder(**kw)

            def create_branch(self, **kw):
                hub.calls.append("create_branch")

            def delete_tag(self, repo_id, *, tag, repo_type=None, **kw):
                import httpx
                from huggingface_hub.errors import RevisionNotFoundError

                hub.calls.append("delete_tag")
                if tag not in hub.tags:  # what the Hub answers for a repo that has no such tag yet
                    req = httpx.Request("DELETE", f"https://huggingface.co/api/datasets/{repo_id}/tag/{tag}")
                    raise RevisionNotFoundError(f"no tag {tag}", response=httpx.Response(404, request=req))
                hub.tags.discard(tag)

            def create_tag(self, repo_id, *, tag, revision=None, repo_type=None, **kw):
                hub.calls.append("create_tag")
                hub.tags.add(tag)

        def upload_file(*, path_or_fileobj, path_in_repo, repo_id, repo_type=None, **kw):
            hub.calls.append("upload_file")
            data = path_or_fileobj if isinstance(path_or_fileobj, bytes) else Path(path_or_fileobj).read_bytes()
            hub.files[path_in_repo] = data

        def validate(card, repo_type=None):
            # The Hub checks the card's YAML header server-side; here: it parses and carries tags.
            hub.calls.append("validate_card")
            assert repo_type == "dataset" and "LeRobot" in (card.data.to_dict().get("tags") or [])

        self.HfApi = FakeHfApi
        self.upload_file = upload_file
        self.validate = validate


def test_push_uploads_the_dataset_card_and_version_tag(dataset_root, monkeypatch):
    import huggingface_hub.constants
    import huggingface_hub.repocard
    import lerobot.datasets.lerobot_dataset as lds

    hub = FakeHub()
    monkeypatch.setattr(lds, "HfApi", hub.HfApi)
    monkeypatch.setattr(huggingface_hub.repocard, "upload_file", hub.upload_file)
    monkeypatch.setattr(huggingface_hub.repocard.RepoCard, "validate", hub.validate)
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.setattr(huggingface_hub.constants, "HF_HUB_OFFLINE", False)  # read once at import
    before = _digest(dataset_root)
    url = push_to_hub(dataset_root, REPO)
    assert url == f"https://huggingface.co/datasets/{REPO}"
    local = {str(p.relative_to(dataset_root)) for p in dataset_root.rglob("*") if p.is_file()}
    assert set(hub.files) == local | {"README.md"}  # every file (no images/ in a video dataset) + the card
    for name in local:
        assert hub.files[name] == (dataset_root / name).read_bytes()
    assert {"meta/info.json", "meta/stats.json", "meta/levr_provenance.json", "meta/tasks.parquet"} <= set(hub.files)
    assert any(f.startswith("videos/observation.images.wrist/") for f in hub.files)
    assert b"LeRobot" in hub.files["README.md"] and b"levr" in hub.files["README.md"]  # card with our tag
    assert hub.tags == {"v3.0"} and hub.repos[REPO]["type"] == "dataset"
    assert hub.calls == ["create_repo", "upload_folder", "validate_card", "upload_file", "delete_tag", "create_tag"]
    assert _digest(dataset_root) == before


def test_offline_push_fails_in_one_sentence_and_keeps_the_dataset(dataset_root):
    before = _digest(dataset_root)
    res = levr("export", "--repo-id", REPO, "--root", str(dataset_root), "--push-to-hub", env={"HF_HUB_OFFLINE": "1"})
    assert res.returncode == 2
    assert res.stderr.strip() == f"levr: cannot push {REPO}: HF_HUB_OFFLINE is set (offline mode); the dataset at {dataset_root} is intact"
    assert _digest(dataset_root) == before
    assert LeRobotDataset(REPO, root=dataset_root, video_backend="pyav").num_episodes == 1


def test_unreachable_hub_fails_in_one_sentence(dataset_root):
    env = {"HF_HUB_OFFLINE": "0", "HF_ENDPOINT": f"http://127.0.0.1:{free_port()}", "HF_TOKEN": "hf_fake",
           "HF_HUB_ETAG_TIMEOUT": "2", "HF_HUB_DOWNLOAD_TIMEOUT": "2"}
    res = levr("export", "--repo-id", REPO, "--root", str(dataset_root), "--push-to-hub", env=env, timeout=180)
    assert res.returncode == 2, res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert "the Hub is unreachable" in res.stderr and "is intact" in res.stderr


def test_a_hub_that_refuses_the_token_fails_in_one_sentence(dataset_root):
    class Refuse(http.server.BaseHTTPRequestHandler):
        def _no(self):
            body = b'{"error": "Invalid credentials in Authorization header"}'
            self.send_response(401)
            self.send_header("Content-Type", "application/json")
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        do_GET = do_POST = do_PUT = do_HEAD = do_DELETE = _no

        def log_message(self, *a):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Refuse)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        env = {"HF_HUB_OFFLINE": "0", "HF_ENDPOINT": f"http://127.0.0.1:{server.server_address[1]}", "HF_TOKEN": "hf_bad"}
        res = levr("export", "--repo-id", REPO, "--root", str(dataset_root), "--push-to-hub", env=env, timeout=180)
    finally:
        server.shutdown()
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip().startswith(f"levr: cannot push {REPO}: the token was refused")
    assert "is intact" in res.stderr


def test_pushing_something_that_is_not_a_dataset(tmp_path):
    with pytest.raises(PushError, match="is not a LeRobot dataset"):
        push_to_hub(tmp_path, REPO)
