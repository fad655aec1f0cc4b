# Kubernetes Indexed Job: 16 pods, each running `svm-insert batch` on a deterministic 1/16 of
# the manifest's rows (`--shard $JOB_COMPLETION_INDEX/16`), into one shared volume. When the Job
# has completed, join the shard reports:
#
#   kubectl apply -f examples/k8s/batch-job.yaml
#   kubectl wait --for=condition=complete job/svm-insert-batch --timeout=2h
#   svm-insert merge-reports /data/out/report-*-of-16.jsonl -o /data/out/report.jsonl
#
# A pod that is retried (backoffLimitPerIndex) redoes only the rows whose output is missing or
# incomplete: outputs are written atomically. Keep `completions`, `parallelism` and the N of
# --shard equal.
apiVersion: batch/v1
kind: Job
metadata:
  name: svm-insert-batch
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: svm-insert
          # An image with svm-insert and a Vulkan driver (e.g. mesa-vulkan-drivers for CPU
          # rendering, or the NVIDIA container toolkit's driver for a GPU).
          image: registry.example.org/svm-insert:latest
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec svm-insert batch /data/manifest.jsonl
              --prop /data/props/chair.glb --height 1.0
              --shard "${JOB_COMPLETION_INDEX}/16"
              --progress plain
              -o /data/out
          resources:
            requests:
              cpu: "8"
              memory: 16Gi
            limits:
              nvidia.com/gpu: 1
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: svm-insert-data
