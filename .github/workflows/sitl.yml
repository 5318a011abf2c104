name: sitl

on:
  push:
  pull_request:
  workflow_dispatch:

jobs:
  tests:
    name: make test
    runs-on: ubuntu-latest
    timeout-minutes: 60
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: Test suite (what .ci/run runs)
        run: bash .ci/run

  compose:
    name: docker compose SITL scenario
    runs-on: ubuntu-latest
    timeout-minutes: 30
    env:
      HEXFTC_RUNS: ${{ github.workspace }}/runs
    steps:
      - uses: actions/checkout@v4
      - name: Prepare the run directory (owned by the runner, written by the containers)
        run: |
          mkdir -p runs/compose
          echo "HEXFTC_UID=$(id -u)" >> "$GITHUB_ENV"
          echo "HEXFTC_GID=$(id -g)" >> "$GITHUB_ENV"
      - name: Validate the compose file
        run: docker compose -f docker/docker-compose.yml config --quiet
      - name: Build the image
        run: docker compose -f docker/docker-compose.yml build
      - name: Fly the circle with a motor failure (the mission's exit code decides)
        run: >
          docker compose -f docker/docker-compose.yml up
          --abort-on-container-exit --exit-code-from mission
      - name: Service logs
        if: always()
        run: docker compose -f docker/docker-compose.yml logs --no-color > runs/compose/services.log 2>&1 || true
      - name: Upload the run directory
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: sitl-run
          path: runs/compose
          if-no-files-found: warn
      - name: Tear down
        if: always()
        run: docker compose -f docker/docker-compose.yml down --volumes --remove-orphans
