# annotate-indexed-job.yaml — `demian annotate --shard I/N` as a Kubernetes indexed Job: pod I
# (JOB_COMPLETION_INDEX) annotates the I-th of N hash partitions of the segments into its own
# store on a shared volume; `demian merge` joins them afterwards (see README, "Sharding on a
# cluster"). Each pod runs a VLM server (vLLM, OpenAI-compatible) as a sidecar of demian,
# so every shard talks to the server on its own node: http://127.0.0.1:8000/v1 (the
# endpoint-per-node pattern; Slurm's is http://$(hostname):8000/v1).
#
#   kubectl apply -f deploy/annotate-indexed-job.yaml
#   kubectl logs -l job-name=demian-annotate -c annotate --prefix   # demian's progress and summary
#   demian merge all.duckdb /shared/shards/shard-*.duckdb            # once every index completed
#
# Logs: demian writes progress and warnings to stderr and its summary JSON line to stdout, which
# Kubernetes keeps per container (`kubectl logs POD -c annotate`); a copy goes to
# /shared/logs/annotate-<index>.log on the volume, which outlives the pods.
# A failed or evicted pod is retried for its index only (backoffLimitPerIndex); the retry skips
# what its store already holds. Change `completions`/`parallelism` and DEMIAN_SHARDS together.
apiVersion: batch/v1
kind: Job
metadata:
  name: demian-annotate
  labels:
    app.kubernetes.io/name: demian-annotate
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 3
  maxFailedIndexes: 16
  template:
    metadata:
      labels:
        app.kubernetes.io/name: demian-annotate
    spec:
      restartPolicy: Never
      volumes:
        - name: shared
          persistentVolumeClaim:
            claimName: demian-shared   # ReadWriteMany: the dataset, the shard stores, the logs
      initContainers:
        # A native sidecar (Kubernetes >= 1.29): started first, ready before `annotate` starts,
        # stopped when it exits, so the pod (and its index) completes.
        - name: vlm
          image: vllm/vllm-openai:latest
          restartPolicy: Always
          args: ["--model", "Qwen/Qwen3-VL-30B-A3B-Instruct", "--host", "127.0.0.1", "--port", "8000"]
          resources:
            limits:
              nvidia.com/gpu: 1
          startupProbe:
            httpGet:
              path: /v1/models
              port: 8000
            periodSeconds: 10
            failureThreshold: 180
      containers:
        - name: annotate
          image: demian:latest   # an image with the demian binary on PATH
          env:
            - name: DEMIAN_SHARDS
              value: "16"
            - name: OPENAI_API_KEY
              valueFrom:
                secretKeyRef:
                  name: demian-vlm
                  key: api-key
                  optional: true
          command: ["/bin/bash", "-c"]
          args:
            - |
              set -euo pipefail
              mkdir -p /shared/shards /shared/logs
              demian annotate /shared/datasets/corpus \
                --store /shared/shards/shard-$JOB_COMPLETION_INDEX.duckdb \
                --shard $JOB_COMPLETION_INDEX/$DEMIAN_SHARDS \
                --backend openai --endpoint http://127.0.0.1:8000/v1 \
                --model Qwen/Qwen3-VL-30B-A3B-Instruct --concurrency 64 --no-thinking -q \
                2>&1 | tee /shared/logs/annotate-$JOB_COMPLETION_INDEX.log
          volumeMounts:
            - name: shared
              mountPath: /shared
