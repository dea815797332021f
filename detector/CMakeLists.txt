# Stage 1 (the FCN pyramid detector) lands here with issue 5; nothing is built yet.
