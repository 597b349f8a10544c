# locbench regression gate for GitHub Actions.
# Copy to .github/workflows/locbench-gate.yml. On every pull request it measures the BASE commit
# and the PR's HEAD in the same job, on the same runner, interleaved (base, head, base, head),
# compares each base/head pair with `locbench compare`, posts the verdict as a sticky PR comment
# and fails the check on a regression (exit 1) or bad input / runs that are not comparable (exit 2).
# Measuring both commits in one job is the reliable mode: hosted runners differ in speed from job
# to job, and a baseline cached from an earlier job compares two machines, not two commits.
name: locbench gate

on:
  pull_request:

permissions:
  contents: read
  pull-requests: write   # to post the gate's comment

concurrency:
  group: locbench-gate-${{ github.ref }}
  cancel-in-progress: true

env:
  # The same benchmark runs for both commits; the gate refuses runs whose configs differ.
  LOCBENCH_METHODS: mean-pose,scancontext,icp
  LOCBENCH_ARGS: --quick --max-frames 40 --threads 2 --seed 0 --no-progress
  LOCBENCH_ROUNDS: "2"   # interleaved base/head pairs; the gate fails only if every pair fails
  LOCBENCH_CACHE_DIR: ${{ github.workspace }}/.locbench-cache   # generated worlds + fitted methods

jobs:
  gate:
    runs-on: ubuntu-latest
    timeout-minutes: 60
    steps:
      - uses: actions/checkout@v4
        with:
          fetch-depth: 0

      - name: Check out the base commit beside the PR
        run: git worktree add ../base "${{ github.event.pull_request.base.sha }}"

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
          # The base commit runs from its own source tree on the same interpreter and packages:
          # PYTHONPATH puts ../base (and its built-in plugins) before the PR's editable install.

      - name: Restore generated worlds and fits
        uses: actions/cache@v4
        with:
          path: .locbench-cache
          key: locbench-data-${{ hashFiles('locbench/sim/**', 'configs/**') }}-${{ github.sha }}
          restore-keys: locbench-data-${{ hashFiles('locbench/sim/**', 'configs/**') }}-

      - name: Measure base and head, interleaved
        run: |
          set -u
          run() {  # run WHICH OUT: a failed method is recorded in OUT (exit 1), anything else stops
            if [ "$1" = base ]; then pp="$PWD/../base:$PWD/../base/plugins"; else pp="$PWD:$PWD/plugins"; fi
            set +e
            PYTHONPATH="$pp" python -m locbench.cli run --methods "$LOCBENCH_METHODS" $LOCBENCH_ARGS --out "$2"
            code=$?
            set -e
            if [ "$code" -ne 0 ] && [ "$code" -ne 1 ]; then exit "$code"; fi
          }
          # An untimed warm-up of both commits fills the caches (world, fits) first.
          run base runs/warmup-base && run head runs/warmup-head && rm -rf runs/warmup-*
          for i in $(seq 1 "$LOCBENCH_ROUNDS"); do
            if [ $((i % 2)) -eq 1 ]; then run base "runs/base-$i"; run head "runs/head-$i"
            else run head "runs/head-$i"; run base "runs/base-$i"; fi
          done

      - name: Compare (the gate)
        id: gate
        run: |
          worst=0; passes=0
          for i in $(seq 1 "$LOCBENCH_ROUNDS"); do
            set +e
            locbench compare "runs/base-$i" "runs/head-$i" \
              --max-error-increase 10% --max-latency-increase 10% --max-storage-increase 5% \
              --max-recall-drop 2% --out "gate-$i.md" --json "gate-$i.json" --append-report
            code=$?
            set -e
            if [ "$code" -eq 0 ]; then passes=$((passes + 1)); fi
            if [ "$code" -gt "$worst" ]; then worst=$code; fi
            if [ ! -f "gate-$i.md" ]; then
              printf '## locbench gate: bad input (exit %s)\n\nSee the job log.\n' "$code" > "gate-$i.md"
            fi
          done
          # Exit 2 (not comparable) always fails; a regression fails when no pair passed.
          if [ "$worst" -eq 2 ]; then code=2; elif [ "$passes" -gt 0 ]; then code=0; else code=1; fi
          {
            echo "<!-- locbench-gate: $passes of $LOCBENCH_ROUNDS interleaved base/head pairs passed -->"
            cat gate-1.md
            for i in $(seq 2 "$LOCBENCH_ROUNDS"); do
              echo ""
              echo "<details><summary>Pair $i of $LOCBENCH_ROUNDS: $(head -n 1 "gate-$i.md" | sed 's/^## //')</summary>"
              echo ""
              cat "gate-$i.md"
              echo ""
              echo "</details>"
            done
            echo ""
            echo "_Plots and run folders: the \`locbench-runs\` artifact of this workflow run._"
          } > gate.md
          echo "code=$code" >> "$GITHUB_OUTPUT"

      - name: Post the verdict as a PR comment
        if: github.event.pull_request.head.repo.full_name == github.repository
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
            gate*.md
            gate*.json
          if-no-files-found: ignore

      - name: Fail on regression (1) or bad input (2)
        if: steps.gate.outputs.code != '0'
        run: |
          echo "locbench compare exited with ${{ steps.gate.outputs.code }}"
          exit ${{ steps.gate.outputs.code }}
