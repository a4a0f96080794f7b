# A flexcrank tolerance study as a Kubernetes Indexed Job: one pod per
# shard, its index in JOB_COMPLETION_INDEX (which flexcrank reads with
# --shards), completions = the number of shards. The config comes from a
# ConfigMap:
#   kubectl create configmap flexcrank-config \
#     --from-file=config.yaml=config/paper-max-stiffness.yaml
# then: kubectl apply -f study-volume.yaml -f tolerance-shards.yaml
#       kubectl wait --for=condition=complete --timeout=24h job/flexcrank-tolerance-shards
#       kubectl apply -f tolerance-merge.yaml
# A failed index is retried (backoffLimitPerIndex) without rerunning the
# others; its shard directory is replaced whole.
apiVersion: batch/v1
kind: Job
metadata:
  name: flexcrank-tolerance-shards
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 8
  backoffLimitPerIndex: 2
  maxFailedIndexes: 4
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: flexcrank:0.5.0
          command: ["flexcrank"]
          args:
            - tolerance
            - --config
            - /config/config.yaml
            - --samples
            - "100000"
            - --seed
            - "1"
            - --duration
            - "1.0"
            - --shards
            - "16"
            - --out
            - /study/shards/shard-$(JOB_COMPLETION_INDEX)
          resources:
            requests:
              cpu: "1"
              memory: 256Mi
            limits:
              memory: 512Mi
          volumeMounts:
            - name: study
              mountPath: /study
            - name: config
              mountPath: /config
              readOnly: true
      volumes:
        - name: study
          persistentVolumeClaim:
            claimName: flexcrank-study
        - name: config
          configMap:
            name: flexcrank-config
