# Merges the shards of tolerance-shards.yaml once that Job is complete
# (Kubernetes has no dependency between Jobs: `kubectl wait` for it first).
# The merge checks every shard's header and rows before it writes, names
# the indices to rerun if any is missing or torn, and then writes
# /study/merged: the outputs an unsharded run writes, byte for byte.
apiVersion: batch/v1
kind: Job
metadata:
  name: flexcrank-tolerance-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: flexcrank:0.5.0
          command: ["flexcrank"]
          args:
            - tolerance
            - merge
            - /study/shards
            - --out
            - /study/merged
          resources:
            requests:
              cpu: "1"
              memory: 256Mi
            limits:
              memory: 1Gi
          volumeMounts:
            - name: study
              mountPath: /study
      volumes:
        - name: study
          persistentVolumeClaim:
            claimName: flexcrank-study
