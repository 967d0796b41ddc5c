# The public repository's CI: the README's test command (`make test`: lint, unit and
# compatibility tests, the chapters under nbval, a clean -W build of the book, every page in
# headless Chromium), then the built book published on GitHub Pages from main.
#
# The CAS data come from the network here (`make data`, part of `make test`: the files the
# book needs, verified); the original toolbox's reference outputs are not public, so the
# compatibility tests that need them skip (the private CI, .ci/run, runs them).
name: CI

on:
  push:
    branches: [main]
  pull_request:
  workflow_dispatch:

permissions:
  contents: read

concurrency:
  group: ci-${{ github.ref }}
  cancel-in-progress: true

jobs:
  test:
    runs-on: ubuntu-latest
    timeout-minutes: 90
    env:
      MPLBACKEND: Agg
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - uses: actions/setup-node@v4
        with:
          node-version: "20"
      - name: System packages (the grader's sandbox; Chromium for the page checks)
        run: |
          sudo apt-get update
          sudo apt-get install -y bubblewrap
          command -v chromium || sudo ln -s "$(command -v google-chrome)" /usr/local/bin/chromium
      - name: make test
        run: make test
      - name: Upload the book
        if: github.event_name == 'push' && github.ref == 'refs/heads/main'
        uses: actions/upload-pages-artifact@v3
        with:
          path: _build/html

  pages:
    needs: test
    if: github.event_name == 'push' && github.ref == 'refs/heads/main'
    runs-on: ubuntu-latest
    permissions:
      pages: write
      id-token: write
    environment:
      name: github-pages
      url: ${{ steps.deployment.outputs.page_url }}
    steps:
      - name: Publish the book on GitHub Pages
        id: deployment
        uses: actions/deploy-pages@v4
