# locbench regression gate for GitHub Actions.
# Copy to .github/workflows/locbench-gate.yml. On every push to main it runs a quick benchmark and
# keeps the run folder as the baseline (in the Actions cache); on every pull request it runs the
# same benchmark, compares it with the latest baseline from main, posts the verdict as a sticky
# PR comment and fails the check on a regression (exit 1) or bad input (exit 2).
name: locbench gate

on:
  push:
    branches: [main]
  pull_request:

permissions:
  contents: read
  pull-requests: write   # to post the gate's comment

concurrency:
  group: locbench-gate-${{ github.ref }}
  cancel-in-progress: true

env:
  # Keep this identical on main and on PRs: the gate compares like with like.
  LOCBENCH_METHODS: mean-pose,scancontext,icp
  LOCBENCH_ARGS: --quick --max-frames 40 --threads 2 --seed 0
  LOCBENCH_CACHE_DIR: ${{ github.workspace }}/.locbench-cache   # generated worlds + fitted methods

jobs:
  gate:
    runs-on: ubuntu-latest
    timeout-minutes: 60
    steps:
      - uses: actions/checkout@v4

      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
          cache: pip

      - name: Install system libraries open3d needs
        run: sudo apt-get update && sudo apt-get install -y libusb-1.0-0 libgl1 libegl1 libx11-6 libgomp1

      - name: Install locbench (CPU torch first)
        run: |
          pip install torch --index-url https://download.pytorch.org/whl/cpu
          pip install -e .

      - name: Restore generated worlds and fits
        uses: actions/cache@v4
        with:
          path: .locbench-cache
          key: locbench-data-${{ hashFiles('locbench/sim/**', 'configs/**') }}-${{ github.sha }}
          restore-keys: locbench-data-${{ hashFiles('locbench/sim/**', 'configs/**') }}-

      - name: Run the quick benchmark
        run: |
          set +e
          locbench run --methods "$LOCBENCH_METHODS" $LOCBENCH_ARGS --out runs/current
          code=$?
          set -e
          # 1 = some method failed: the run folder records it and the gate reports it.
          if [ "$code" -ne 0 ] && [ "$code" -ne 1 ]; then exit "$code"; fi

      # ---- main: the run becomes the baseline ------------------------------------------------
      - name: Save the baseline
        if: github.event_name == 'push'
        run: cp -r runs/current runs/baseline
      - if: github.event_name == 'push'
        uses: actions/cache/save@v4
        with:
          path: runs/baseline
          key: locbench-baseline-${{ github.sha }}

      # ---- pull requests: compare with the latest baseline from main -------------------------
      # Caches written on the default branch are readable from pull requests; the prefix match
      # picks the newest baseline when the base commit itself has none.
      - name: Restore the baseline from main
        if: github.event_name == 'pull_request'
        uses: actions/cache/restore@v4
        with:
          path: runs/baseline
          key: locbench-baseline-${{ github.event.pull_request.base.sha }}
          restore-keys: locbench-baseline-

      - name: Compare (the gate)
        if: github.event_name == 'pull_request'
        id: gate
        run: |
          if [ ! -f runs/baseline/results.json ]; then
            printf '## locbench gate: no baseline yet\n\nNo baseline run from main was found in the cache; this run will not be gated. Push to main once to create one.\n' > gate.md
            echo "code=0" >> "$GITHUB_OUTPUT"
            exit 0
          fi
          set +e
          locbench compare runs/baseline runs/current \
            --max-error-increase 10% --max-latency-increase 25% --max-storage-increase 5% \
            --out gate.md --json gate.json
          code=$?
          set -e
          if [ ! -f gate.md ]; then
            printf '## locbench gate: bad input (exit %s)\n\nSee the job log.\n' "$code" > gate.md
          fi
          {
            echo ""
            echo "<details><summary>Full report of this PR's run</summary>"
            echo ""
            cat runs/current/reports/report.md
            echo ""
            echo "</details>"
          } >> gate.md
          echo "code=$code" >> "$GITHUB_OUTPUT"

      - name: Post the verdict as a PR comment
        if: github.event_name == 'pull_request' && github.event.pull_request.head.repo.full_name == github.repository
        uses: actions/github-script@v7
        with:
          script: |
            const fs = require('fs');
            const marker = '<!-- locbench-gate -->';
            let body = marker + '\n' + fs.readFileSync('gate.md', 'utf8');
            if (body.length > 65000) body = body.slice(0, 65000) + '\n\n_(truncated)_';
            const { owner, repo } = context.repo;
            const issue_number = context.issue.number;
            const comments = await github.paginate(github.rest.issues.listComments, { owner, repo, issue_number });
            const previous = comments.find(c => c.body && c.body.startsWith(marker));
            if (previous) {
              await github.rest.issues.updateComment({ owner, repo, comment_id: previous.id, body });
            } else {
              await github.rest.issues.createComment({ owner, repo, issue_number, body });
            }

      - name: Keep the run folders
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: locbench-runs
          path: |
            runs/
            gate.md
            gate.json
          if-no-files-found: ignore

      - name: Fail on regression (1) or bad input (2)
        if: github.event_name == 'pull_request' && steps.gate.outputs.code != '0'
        run: |
          echo "locbench compare exited with ${{ steps.gate.outputs.code }}"
          exit ${{ steps.gate.outputs.code }}
