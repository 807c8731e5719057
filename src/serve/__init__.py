"""``curveflow serve``: the graph canvas in a browser, and its HTTP API.

One job per module:

- :mod:`~curveflow.serve.app` — :func:`create_app`, middleware, JSON error answers;
- :mod:`~curveflow.serve.routes` — the endpoints (docs/serve-api.md);
- :mod:`~curveflow.serve.auth` — access token, cookie, Host and Origin checks;
- :mod:`~curveflow.serve.sandbox` — paths kept inside ``--root``;
- :mod:`~curveflow.serve.session` — the served graph document, its file, its revision;
- :mod:`~curveflow.serve.checking` — what of a draft can run, node signatures;
- :mod:`~curveflow.serve.runs` — debounced, superseded runs and node states;
- :mod:`~curveflow.serve.events` — server-sent events;
- :mod:`~curveflow.serve.preview` — values encoded for display;
- :mod:`~curveflow.serve.static` — the built canvas bundle.

Needs the ``serve`` extra (Starlette and uvicorn).
"""
