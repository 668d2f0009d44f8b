def main():
    print("phi")
