# learned-instructor.sh — the learned instructor's part of the experiment (issue 15), as a shell
# function for scripts/experiment to source:
#
#   . "$root/scripts/learned-instructor.sh"
#   learned_instructor DEMIAN DIR STORE REWARDS [SEED]
#
# runs, each step skipped when its output exists (so a rerun resumes):
#   demian sft --recipe softmax  -> DIR/sft          (targets drawn from softmax(w/T), "" = abstain)
#   demian train-instructor      -> DIR/ckpt         (1 thread, --seed SEED, per task every 4th episode held out)
#   demian evaluate-instructor   -> DIR/offline.json (held-out figures; "paraphrased" inside)
# and prints the checkpoint directory. REWARDS is the held-out reward table the embedded
# instructor reads (rates as fractions: a `demian rewards --out` file). The closed-loop row then
# serves it exactly where the embedded instructor is served:
#   demian serve --upstream URL --listen 127.0.0.1:0 --mode sync --instructor learned --checkpoint CKPT ...
# Environment: LEARNED_INSTRUCTOR_STEPS (default 600), LEARNED_INSTRUCTOR_HOLDOUT (default 4: per task
# every 4th episode is held out for offline.json and not trained on; 0 = none),
# LEARNED_INSTRUCTOR_SEGMENTS (first|all, default all: one example per annotated segment).
learned_instructor() {
  local demian=$1 dir=$2 store=$3 rewards=$4 seed=${5:-0}
  mkdir -p "$dir"
  if [ ! -f "$dir/sft/examples.jsonl" ]; then
    rm -rf "$dir/sft"
    "$demian" sft --store "$store" --rewards "$rewards" --reward-units fraction --recipe softmax \
      --segment-policy "${LEARNED_INSTRUCTOR_SEGMENTS:-all}" --seed "$seed" --out "$dir/sft" >"$dir/sft.log" 2>&1 || {
      cat "$dir/sft.log" >&2; return 1; }
  fi
  "$demian" train-instructor --sft "$dir/sft" --out "$dir/ckpt" --threads 1 --seed "$seed" \
    --steps "${LEARNED_INSTRUCTOR_STEPS:-600}" --holdout-every "${LEARNED_INSTRUCTOR_HOLDOUT:-4}" >"$dir/train.json" 2>"$dir/train.log" || {
    tail -5 "$dir/train.log" >&2; return 1; }
  if [ ! -s "$dir/offline.json" ]; then
    "$demian" evaluate-instructor --checkpoint "$dir/ckpt" >"$dir/offline.json" 2>"$dir/evaluate.log" || {
      tail -5 "$dir/evaluate.log" >&2; return 1; }
  fi
  echo "$dir/ckpt"
}
