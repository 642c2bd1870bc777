"""The leaderboard web app (FastAPI): HTML pages and a JSON API over a :class:`~.store.Store`.

- ``GET /``, ``/index.html``, ``/boards/<task>-<split>.html``, ``/submissions/<id>.html``: pages;
  ``/boards/<task>-<split>.png``: the board's RR_blind chart; ``/submissions/<id>-curves.png``: an
  entry's attached learning curves.
- ``GET /api/boards/<task>/<split>``, ``GET /api/submissions/<id>``: JSON.
- ``POST /api/submissions`` with ``Authorization: Bearer <token>`` and a results file as the body:
  201 and the new id, or a 4xx with ``{"error": reason}`` (401 token, 409 duplicate, 413 too
  large, 422 not a complete, valid results file of this benchmark version, 429 daily cap).
- ``POST /api/agents?task=<task>&entry=<agent file in the archive>`` with a bearer token and a zip
  of the agent as the body: queues a verified evaluation on the challenge split (:mod:`.queue`);
  201 and the job's id, or a 4xx as above. ``GET /api/jobs/<id>`` (and the page
  ``/jobs/<id>.html``): the job's state (queued, running, done with its submission's id, failed
  with the reason, which only the job's submitter sees: send their token).

Run it with ``midbench leaderboard serve``.
"""

from __future__ import annotations

from fastapi import FastAPI, Request
from fastapi.responses import HTMLResponse, JSONResponse, RedirectResponse, Response
from starlette.concurrency import run_in_threadpool

from midbench.envs import splits

from .curves import curves_png
from .pages import board_chart, board_page, has_chart, index_page, job_page, submission_page
from .queue import MAX_ARCHIVE_BYTES, JobQueue
from .store import MAX_SUBMISSION_BYTES, Store, SubmissionError


def _error(status: int, message: str) -> JSONResponse:
    return JSONResponse({"error": message}, status_code=status)


def _bearer(request: Request) -> str | None:
    """The token of an ``Authorization: Bearer <token>`` header, or None."""
    authorization = request.headers.get("authorization", "")
    return authorization[7:].strip() if authorization.lower().startswith("bearer ") else None


async def _read_capped(request: Request, limit: int = MAX_SUBMISSION_BYTES) -> bytes:
    declared = request.headers.get("content-length")
    if declared is not None and declared.isdigit() and int(declared) > limit:
        raise SubmissionError(f"the submission is {declared} bytes; at most {limit} are taken", 413)
    body = bytearray()
    async for chunk in request.stream():
        body += chunk
        if len(body) > limit:
            raise SubmissionError(f"the submission is over {limit} bytes", 413)
    return bytes(body)


def _not_found_page(what: str) -> HTMLResponse:
    return HTMLResponse(f"<!doctype html><title>not found</title><p>No such {what}.</p>", status_code=404)


async def _page(fetch, key: int, render, what: str) -> HTMLResponse | str:
    """The HTML page of one stored thing (a submission, a job), or a 404 page naming what is missing."""
    found = await run_in_threadpool(fetch, key)
    return _not_found_page(what) if found is None else render(found)


def create_app(store: Store) -> FastAPI:
    """The leaderboard's web app over ``store``: the pages, the JSON API and ``POST /api/submissions``
    (bearer token). A client's mistake is a 4xx with a JSON ``error``; nothing else leaks a trace."""
    app = FastAPI(title="MidBench leaderboard", docs_url=None, redoc_url=None)
    queue = JobQueue(store)

    @app.exception_handler(SubmissionError)
    async def refused(request: Request, error: SubmissionError):  # the client's mistake, said back
        return _error(error.status, str(error))

    @app.exception_handler(Exception)
    async def unexpected(request: Request, error: Exception):  # never a stack trace to a client
        return _error(500, "internal error; the submission was not stored")

    @app.get("/", include_in_schema=False)
    async def root():
        return RedirectResponse("/index.html")

    @app.get("/index.html", response_class=HTMLResponse)
    async def index():
        return index_page(await run_in_threadpool(store.boards))

    @app.get("/boards/{name}.html", response_class=HTMLResponse)
    async def board_html(name: str):
        task, _, split = name.partition("-")
        board = await run_in_threadpool(store.board, task, split)
        if board is None:
            return _not_found_page("board")
        return board_page(board, splits.benchmark_version())

    @app.get("/boards/{name}.png")
    async def board_png(name: str):
        task, _, split = name.partition("-")
        board = await run_in_threadpool(store.board, task, split)
        if board is None or not has_chart(board):
            return _error(404, f"no chart for {name}: the board has no entries or no blind entry yet")
        return Response(await run_in_threadpool(board_chart, board), media_type="image/png")

    @app.get("/submissions/{submission_id}.html", response_class=HTMLResponse)
    async def submission_html(submission_id: int):
        return await _page(store.submission, submission_id, submission_page, "submission")

    @app.get("/submissions/{submission_id}-curves.png")
    async def curves_png_route(submission_id: int):
        rows = await run_in_threadpool(store.curves, submission_id)
        if rows is None:
            return _error(404, f"submission {submission_id} has no curves attached")
        return Response(await run_in_threadpool(curves_png, rows, f"submission {submission_id}"),
                        media_type="image/png")

    async def attach(submission_id: int, request: Request, attach_to_store):
        """An attachment to one's own entry (curves, an encoder card): the store checks and keeps it."""
        body = await _read_capped(request)
        await run_in_threadpool(attach_to_store, _bearer(request), submission_id, body)
        return JSONResponse({"id": submission_id, "url": f"/submissions/{submission_id}.html"}, status_code=201)

    @app.post("/api/submissions/{submission_id}/curves", status_code=201)
    async def attach_curves(submission_id: int, request: Request):
        return await attach(submission_id, request, store.attach_curves)

    @app.post("/api/submissions/{submission_id}/encoder", status_code=201)
    async def attach_encoder(submission_id: int, request: Request):
        return await attach(submission_id, request, store.attach_encoder)

    @app.post("/api/agents", status_code=201)
    async def submit_agent(request: Request, task: str = "", entry: str = ""):
        body = await _read_capped(request, MAX_ARCHIVE_BYTES)
        job_id = await run_in_threadpool(queue.submit_agent, _bearer(request), task, body, entry)
        return JSONResponse({"job": job_id, "url": f"/jobs/{job_id}.html"}, status_code=201)

    @app.get("/jobs/{job_id}.html", response_class=HTMLResponse)
    async def job_html(job_id: int):
        return await _page(queue.job, job_id, job_page, "job")

    @app.get("/api/jobs/{job_id}")
    async def job_json(job_id: int, request: Request):
        job = await run_in_threadpool(queue.job, job_id, _bearer(request))
        return job if job is not None else _error(404, f"no job {job_id}")

    @app.get("/api/boards/{task}/{split}")
    async def board_json(task: str, split: str):
        board = await run_in_threadpool(store.board, task, split)
        return board if board is not None else _error(404, f"no board for {task} {split}")

    @app.get("/api/submissions/{submission_id}")
    async def submission_json(submission_id: int):
        submission = await run_in_threadpool(store.submission, submission_id)
        return submission if submission is not None else _error(404, f"no submission {submission_id}")

    @app.post("/api/submissions", status_code=201)
    async def submit(request: Request):
        body = await _read_capped(request)
        submission_id = await run_in_threadpool(store.submit, _bearer(request), body)
        return JSONResponse({"id": submission_id, "url": f"/submissions/{submission_id}.html"}, status_code=201)

    return app
